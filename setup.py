"""ament_python package definition for flightwind_ros.

On a ROS 2 machine ``colcon build`` uses this file; elsewhere
``pip install -e '.[ros,test]'`` installs the same package with rclpy and the
message packages taken from PyPI wheels (the ``ros`` extra).
"""
import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "flightwind_ros"

NODES = [
    "trajectory",
    "quad_controller",
    "quad_plant",
    "quad_sensors",
    "wind_field",
    "turbine_plant",
    "turbine_controller",
    "grid_interface",
    "bag_recorder",
    "bag_replay",
]


def tree(src):
    """Return data_files entries that install folder ``src`` under share/<pkg>."""
    entries = {}
    for path in glob(os.path.join(src, "**", "*"), recursive=True):
        if os.path.isfile(path):
            dest = os.path.join("share", PACKAGE, os.path.dirname(path))
            entries.setdefault(dest, []).append(path)
    return sorted(entries.items())


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        *tree("config"),
        *tree("msg_docs"),
    ],
    python_requires=">=3.10",
    install_requires=[
        "numpy>=1.24",
        "scipy>=1.10",
        "pyyaml>=6.0",
        "control>=0.10,<0.11",
        "matplotlib>=3.7",
        "rosbags>=0.10",
        "mcap>=1.1",
        "mcap-ros2-support>=0.5",
        "rainflow>=3.2,<4",
        "pymavlink>=2.4.40",
        "allantools>=2019.9",
        # compiled hot paths (BEM, quadrotor plant); every kernel has a numpy fallback
        "numba>=0.60",
    ],
    extras_require={
        # On a ROS 2 Jazzy machine these come from the distribution instead.
        "ros": [
            "ros-jazzy-rclpy",
            "ros-jazzy-rmw-fastrtps-cpp",
            "ros-jazzy-std-msgs",
            "ros-jazzy-geometry-msgs",
            "ros-jazzy-sensor-msgs",
            "ros-jazzy-nav-msgs",
            "ros-jazzy-trajectory-msgs",
            "ros-jazzy-diagnostic-msgs",
            "ros-jazzy-rosgraph-msgs",
        ],
        "test": [
            "pytest>=7",
            "pytest-timeout>=2.1",
        ],
        "export": ["pyarrow>=12"],
    },
    zip_safe=True,
    maintainer="flightwind_ros developers",
    maintainer_email="dev@flightwind.invalid",
    description="Quadrotor and wind-turbine simulation as ROS 2 nodes with SIL/HIL bridges and rosbag2 recording.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "flightwind = flightwind_ros.cli:main",
            *[f"{n} = flightwind_ros.nodes.{n}:main" for n in NODES],
        ],
    },
)
