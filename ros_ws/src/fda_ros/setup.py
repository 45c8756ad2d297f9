from setuptools import find_packages, setup

package_name = 'fda_ros'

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
        'The ROS layer the nodes share: QoS profiles, declared parameters, topic names, '
        'the lean executor, publisher-verified subscriptions, the per-run domain id and '
        'the node main loop.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [],
    },
)
