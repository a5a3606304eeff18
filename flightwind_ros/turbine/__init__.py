"""flightwind_ros.turbine."""
