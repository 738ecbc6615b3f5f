from setuptools import find_packages, setup

package_name = 'ocmpc_recording'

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
    description='Learning from the cell: random pushes over topics, pushes recorded into the '
    'dataset schema, episodes to rosbag2 MCAP and back, the Pushing-Dataset importer.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'random_pusher = ocmpc_recording.random_pusher_node:main',
            'push_recorder = ocmpc_recording.push_recorder_node:main',
            'episode_recorder = ocmpc_recording.episode_recorder_node:main',
            'replay = ocmpc_recording.replay_node:main',
            'import_pushing_dataset = ocmpc_recording.import_pushing_dataset:main',
        ],
    },
)
