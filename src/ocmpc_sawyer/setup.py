from setuptools import find_packages, setup

package_name = 'ocmpc_sawyer'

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
    description='Acting: the Sawyer arm\'s kinematics (after Rethink Robotics\' Apache-2.0 '
    'sawyer_description) and the finger-tip inverse kinematics the push executor uses.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'push_executor = ocmpc_sawyer.push_executor_node:main',
        ],
    },
)
