"""Test-session isolation: every session gets its own ROS domain on loopback."""
import os
import random

# Set before anything imports rclpy, so parallel sessions (CI, benchmarks, other
# developers' runs) never discover each other.
if "ROS_DOMAIN_ID" not in os.environ:
    os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 101))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("MPLBACKEND", "Agg")
