"""ament_python package setup: installs the library, config, sample bags and executables."""

import glob

from setuptools import find_packages, setup

PACKAGE = 'ride_vibration'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob.glob('config/*.yaml')),
        ('share/' + PACKAGE + '/bags', glob.glob('bags/**/*', recursive=True)),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ride_vibration developers',
    maintainer_email='ride-vibration@example.com',
    description='Real-time railway carbody vertical vibration and ride comfort for ROS 2.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'ride-vibration = ride_vibration.cli:main',
        ],
    },
)
