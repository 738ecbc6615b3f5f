from glob import glob

from setuptools import find_packages, setup

package_name = 'ocmpc_bringup'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/config', glob('config/*.xml') + glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ocmpc maintainers',
    maintainer_email='maintainers@ocmpc.invalid',
    description='Bring-up of ocmpc: the demo graph (one list of nodes and parameters), its launch '
    'file, the process runner and the demo.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'demo = ocmpc_bringup.demo:main',
            'goal_image = ocmpc_bringup.goal_image_node:main',
            'params_dump = ocmpc_bringup.params_dump_node:main',
            'live_view = ocmpc_bringup.live_view_node:main',
            'record_pushes = ocmpc_bringup.record_pushes:main',
            'security_policy = ocmpc_bringup.security_policy:main',
            'node_reference = ocmpc_bringup.node_reference:main',
        ],
    },
)
