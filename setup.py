"""ament_python build of tethernet_ros; also a plain pip-installable package."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'tethernet_ros'

setup(
    name=PACKAGE,
    version='0.2.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config',  # params files, the RViz config, the Foxglove layouts
         glob('config/*.yaml') + glob('config/*.rviz') + glob('config/*.json')),
        (f'share/{PACKAGE}/launch', glob('launch/*.launch.py')),
    ],
    package_data={PACKAGE: ['py.typed']},
    python_requires='>=3.10,<3.13',
    install_requires=[
        'numpy>=1.26',
        'numba>=0.59',
        'PyYAML>=6',
        'matplotlib>=3.8',
        'tqdm>=4.66',
        'mcap>=1.2',
        'mcap-ros2-support>=0.5',
        'zstandard>=0.22',
        'pymcap-cli>=0.30',
        'rerun-sdk>=0.39,<0.42',
        'dask[distributed]>=2024.1',
        'foxglove-sdk>=0.30,<0.31',
        'scipy>=1.11',
    ],
    extras_require={
        'ros': [
            'ros-jazzy-rclpy',
            'ros-jazzy-common-interfaces',
            'ros-jazzy-rmw-fastrtps-cpp',
        ],
        'test': ['pytest>=8', 'pytest-xdist>=3.5', 'ruff>=0.8', 'rosbags>=0.11',
                 'websockets>=13', 'protobuf>=5',
                 'rosdoc2>=0.2,<0.3'],  # rosdoc2: the API reference (test/test_docs.py)
    },
    zip_safe=False,
    maintainer='tethernet_ros developers',
    maintainer_email='tethernet@example.com',
    description='Tether-net deployment and capture rehearsal for ROS 2 Jazzy.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'tethernet = tethernet_ros.cli.main:main',
            'capture_node = tethernet_ros.cli.node:main',
            'tethernet_gnc_example = tethernet_ros.ros.gnc_example:main',
        ],
    },
)
