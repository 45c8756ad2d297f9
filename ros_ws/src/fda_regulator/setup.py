import glob  # noqa: F401

from setuptools import find_packages, setup

package_name = 'fda_regulator'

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
        'Nominal controller and the on-line fault accommodation regulator, and the '
        'regulator node.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'regulator = fda_regulator.regulator_node:main',
        ],
    },
)
