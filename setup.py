"""ament_python package setup: the library, config, sample bags, launch file, executables."""

import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'ride_vibration'


def tree(folder):
    """Return data_files entries that install ``folder`` under share/, keeping subfolders."""
    entries = {}
    for path in glob.glob(os.path.join(folder, '**', '*'), recursive=True):
        if os.path.isfile(path):
            entries.setdefault(os.path.join('share', PACKAGE, os.path.dirname(path)),
                               []).append(path)
    return sorted(entries.items())


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        *tree('config'),
        *tree('bags'),
        *tree('launch'),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ride_vibration developers',
    maintainer_email='ride-vibration@example.com',
    description='Real-time railway carbody vertical vibration and ride comfort for ROS 2.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'ride-vibration = ride_vibration.cli:main',
            'record = ride_vibration.ros.recorder:main',
            'replay = ride_vibration.ros.player:main',
            'ride_vibration_node = ride_vibration.ros.node:main',
            'telemetry_sim = ride_vibration.ros.telemetry_sim:main',
            'track_server = ride_vibration.ros.track_server:main',
        ],
    },
)
