"""flightwind_ros.analysis."""
