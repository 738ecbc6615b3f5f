from setuptools import find_packages, setup

package_name = 'ocmpc_evaluation'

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
    description='Evaluation of ocmpc: the closed-loop benchmark with its scenarios, metrics and '
    'report, model evaluations and speed benchmarks.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'benchmark = ocmpc_evaluation.benchmark:main',
            'results_report = ocmpc_evaluation.results_report:main',
            'eval_forward = ocmpc_evaluation.eval_forward:main',
            'eval_correction = ocmpc_evaluation.eval_correction:main',
            'bench_cell = ocmpc_evaluation.bench_cell:main',
            'bench_perception = ocmpc_evaluation.bench_perception:main',
            'bench_cem = ocmpc_evaluation.bench_cem:main',
            'graph_demos = ocmpc_evaluation.graph_demos:main',
            'interaction_probe = ocmpc_evaluation.interaction_probe:main',
            'sim_model_probe = ocmpc_evaluation.sim_model_probe:main',
            'imp_plan_probe = ocmpc_evaluation.imp_plan_probe:main',
            'bench_ik = ocmpc_evaluation.bench_ik:main',
            'bench_ray = ocmpc_evaluation.bench_ray:main',
            'soak = ocmpc_evaluation.soak:main',
        ],
    },
)
