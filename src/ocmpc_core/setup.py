from setuptools import find_packages, setup

package_name = 'ocmpc_core'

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
    description='Contracts and foundations of ocmpc: topics and QoS, node runtime, image codec, '
    'pose and stamp messages, camera model, push envelope, weights file, dataset schema and '
    'loader, training log.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [],
    },
)
