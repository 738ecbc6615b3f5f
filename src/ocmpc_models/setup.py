from setuptools import find_packages, setup

package_name = 'ocmpc_models'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ocmpc maintainers',
    maintainer_email='maintainers@ocmpc.invalid',
    description='The networks of ocmpc and their configs (forward model, w/o IN, implicit, flow, '
    'analytic, correction, U-Net) and their weights I/O.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
        ],
    },
)
