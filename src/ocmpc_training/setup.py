from setuptools import find_packages, setup

package_name = 'ocmpc_training'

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
    description='Training for every ocmpc model family, from push datasets: checkpoints, resume, '
    'progress, loss plots, model cards.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'train_forward = ocmpc_training.train_forward:main',
            'train_correction = ocmpc_training.train_correction:main',
            'train_segmentation = ocmpc_training.train_segmentation:main',
        ],
    },
)
