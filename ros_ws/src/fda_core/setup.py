from setuptools import find_packages, setup

package_name = 'fda_core'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed', 'networks/*.json']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FDA maintainers',
    maintainer_email='fda-maintainers@example.com',
    description=(
        'The pure shared core, free of any middleware: message codes, errors, '
        'expressions, signal histories, the nominal models of the text and the NN model '
        'files with the nominal controllers and predictor built from them.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [],
    },
)
