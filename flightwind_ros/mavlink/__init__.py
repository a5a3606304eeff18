"""flightwind_ros.mavlink."""
