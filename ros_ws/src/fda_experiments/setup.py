from setuptools import find_packages, setup

package_name = 'fda_experiments'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed', 'training.yaml', 'claims/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FDA maintainers',
    maintainer_email='fda-maintainers@example.com',
    description=(
        'Experiments apart from the run path: the reproduction report, detection tuning, '
        'benchmarks, the robustness campaign, chapter V identification and the training '
        'of the off-line NN models.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'reproduce = fda_experiments.reproduce:main',
            'tune = fda_experiments.tune:main',
            'bench = fda_experiments.bench:main',
            'identify = fda_experiments.identify:main',
            'train_models = fda_experiments.train_models:main',
        ],
    },
)
