"""flightwind_ros.quad."""
