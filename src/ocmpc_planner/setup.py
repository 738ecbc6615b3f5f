from glob import glob

from setuptools import find_packages, setup

package_name = 'ocmpc_planner'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # the shipped weights and their cards live in this package (models/, linked from the
        # repository's top-level models/), so a workspace of src/ alone installs them and nodes
        # find them by name from any directory
        ('share/' + package_name + '/models', sorted(glob('models/*'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ocmpc maintainers',
    maintainer_email='maintainers@ocmpc.invalid',
    description='Deciding for ocmpc: the object-centric forward model, CEM planner, MPC loop, '
    'episode core and planner node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'planner = ocmpc_planner.planner_node:main',
        ],
    },
)
