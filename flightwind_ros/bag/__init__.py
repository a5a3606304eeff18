"""flightwind_ros.bag."""
