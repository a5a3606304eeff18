"""flightwind_ros.wind."""
