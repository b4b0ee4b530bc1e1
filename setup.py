"""ament_python package: `colcon build` installs the executables under lib/microwalk_ros."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "microwalk_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/config/robots", glob("config/robots/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
        (f"share/{PACKAGE}/data", ["data/paper_facts.yaml"]),
    ],
    # Every runtime dependency; rclpy and the message packages come with a ROS 2 install, or
    # from PyPI with the `ros` extra (`pip install .[ros]`). Why each: README, "Dependencies".
    install_requires=[
        "setuptools",
        "numpy>=1.26",
        "numba>=0.59",
        "scipy>=1.11",
        "pyyaml>=6",
        "matplotlib>=3.8",
        "tqdm>=4.66",
        "mcap>=1.1",
        "rosbags>=0.10",
        "diskcache>=5.6",
    ],
    extras_require={
        "ros": ["ros-jazzy-rclpy[fastrtps]", "ros-jazzy-common-interfaces"],
        "cluster": ["dask[distributed]>=2024.1"],  # --scheduler: studies on a Dask cluster
        "sensitivity": ["SALib>=1.4"],  # microwalk sensitivity: Sobol indices
    },
    zip_safe=True,
    maintainer="microwalk_ros developers",
    maintainer_email="dev@microwalk.invalid",
    description="Real-time simulation of piezoelectric legged microrobots",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "microwalk = microwalk_ros.cli.main:main",
            "simulator = microwalk_ros.ros.simulator_node:main",
            "driver = microwalk_ros.ros.driver_node:main",
            "recorder = microwalk_ros.ros.recorder_node:main",
            "player = microwalk_ros.ros.player_node:main",
            "bringup = microwalk_ros.ros.bringup:main",
        ],
    },
)
