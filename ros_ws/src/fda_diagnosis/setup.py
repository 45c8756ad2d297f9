import glob  # noqa: F401

from setuptools import find_packages, setup

package_name = 'fda_diagnosis'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FDA maintainers',
    maintainer_email='fda-maintainers@example.com',
    description=(
        'Fault detection and diagnosis against the post-failure model bank, and the '
        'detector node.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'detector = fda_diagnosis.detector_node:main',
            'diagnosis = fda_diagnosis.diagnosis_node:main',
        ],
    },
)
