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
    "mavlink_bridge",
    "plc_bridge",
    "fault_injector",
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
        "pyserial>=3.5",   # pymavlink's serial transport (a Pixhawk on USB)
        "fastcrc>=0.3",    # pymavlink's compiled X.25 CRC: the pure-Python one is most of a HIL step's cost
        "allantools>=2019.9",
        # World Magnetic Model (NOAA WMM2025 coefficients) for the magnetometer field
        "pygeomag>=1.1,<2",
        # compiled hot paths (BEM, quadrotor plant); every kernel has a numpy fallback
        "numba>=0.60",
        # single-threaded BLAS for the turbulence box's many small Cholesky factors (threaded OpenBLAS
        # collapses on a loaded machine: 35-60 s instead of 3 s for a 600 s, 15 x 15 box)
        "threadpoolctl>=3.1",
        # progress bars of long CLI solves (`bem surface`), one line per update off a terminal
        "tqdm>=4.60",
        # plc_bridge: Modbus TCP server the turbine's PLC talks to (its SimDevice access hook: 3.16+)
        "pymodbus>=3.16,<4",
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
            "dask[distributed]>=2024.1",   # test_campaign: LocalCluster and TCP scheduler runs
        ],
        "export": ["pyarrow>=12"],
        # flightwind campaign: Dask executor (local cores or a cluster), Parquet results
        "campaign": ["dask[distributed]>=2024.1", "pyarrow>=12", "tqdm>=4.60"],
        # flightwind station: the web page (NiceGUI bundles its JS), the Foxglove WebSocket server; and what its
        # tests drive it with (Playwright on the system chromium, a WebSocket client, the schemas' decoders)
        "station": ["nicegui>=3.0", "foxglove-sdk>=0.30,<1", "playwright>=1.40", "websockets>=12",
                    "protobuf>=4", "jsonschema>=4"],
        # controller.type rosco: NREL ROSCO's compiled DISCON (libdiscon.so + NREL-5MW DISCON.IN), loaded by ctypes.
        # This extra pulls ROSCO's whole toolbox tree (wisdem, ~146 packages, 1.4 GB); the library alone needs
        # none of it: `pip install --no-deps 'rosco>=2.10,<3'` (21 MB wheel) is what scripts/setup does.
        "rosco": ["rosco>=2.10,<3"],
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
