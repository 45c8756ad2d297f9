import glob  # noqa: F401

from setuptools import find_packages, setup

package_name = 'fda_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/scenarios', sorted(glob.glob('scenarios/*.yaml'))),
        ('share/' + package_name + '/config', ['config/fastdds_loopback.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FDA maintainers',
    maintainer_email='fda-maintainers@example.com',
    description=(
        'Runs of the FDA graph: recorder to MCAP bags, in-process and multi-process runs, '
        'summaries, the offline lock-step run and bag replay.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recorder = fda_bringup.recorder_node:main',
            'run = fda_bringup.run:main',
            'relay = fda_bringup.relay_node:main',
        ],
    },
)
