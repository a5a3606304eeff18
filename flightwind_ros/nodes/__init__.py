"""flightwind_ros.nodes."""
