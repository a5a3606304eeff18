"""Pure numpy helpers shared by every model (no rclpy here)."""
