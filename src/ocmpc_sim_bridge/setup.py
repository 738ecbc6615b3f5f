from setuptools import find_packages, setup

package_name = 'ocmpc_sim_bridge'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', ['launch/sim_demo.launch.py']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ocmpc maintainers',
    maintainer_email='maintainers@ocmpc.invalid',
    description='The stand-in world for ocmpc: MuJoCo pushing cell, its ROS 2 bridge node, demo and benchmarks.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim_bridge = ocmpc_sim_bridge.sim_bridge_node:main',
            'scripted_pusher = ocmpc_sim_bridge.scripted_pusher_node:main',
            'demo = ocmpc_sim_bridge.demo:main',
            'bench_cell = ocmpc_sim_bridge.bench_cell:main',
            'collect = ocmpc_sim_bridge.collect:main',
            'bench_perception = ocmpc_sim_bridge.bench_perception:main',
            'make_segmentation_set = ocmpc_sim_bridge.make_segmentation_set:main',
            'goal_publisher = ocmpc_sim_bridge.goal_publisher_node:main',
            'bench_cem = ocmpc_sim_bridge.bench_cem:main',
            'benchmark = ocmpc_sim_bridge.benchmark:main',
            'results_report = ocmpc_sim_bridge.results_report:main',
        ],
    },
)
