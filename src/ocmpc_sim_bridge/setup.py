from setuptools import find_packages, setup

package_name = 'ocmpc_sim_bridge'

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
    description='The stand-in world for ocmpc: the MuJoCo pushing cell, its ROS 2 bridge node, '
    'goal publisher, scripted pusher and sim-only data tools.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim_bridge = ocmpc_sim_bridge.sim_bridge_node:main',
            'goal_publisher = ocmpc_sim_bridge.goal_publisher_node:main',
            'scripted_pusher = ocmpc_sim_bridge.scripted_pusher_node:main',
            'collect = ocmpc_sim_bridge.collect:main',
            'make_segmentation_set = ocmpc_sim_bridge.make_segmentation_set:main',
        ],
    },
)
