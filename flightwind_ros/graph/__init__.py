"""flightwind_ros.graph."""
