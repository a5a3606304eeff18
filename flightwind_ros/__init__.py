"""flightwind_ros: quadrotor and wind-turbine simulation as ROS 2 nodes."""

__version__ = "0.1.0"
