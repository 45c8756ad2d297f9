import glob  # noqa: F401

from setuptools import find_packages, setup

package_name = 'fda_plant'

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
        'Simulated plants of the text with injectable failures and measurement noise, '
        'and the plant node.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant = fda_plant.plant_node:main',
            'motor_driver = fda_plant.motor_driver_node:main',
            'motor_bridge = fda_plant.bridge_node:main',
        ],
    },
)
