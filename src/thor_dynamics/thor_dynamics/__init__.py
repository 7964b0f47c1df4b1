"""THOR monocopter and transition dynamics, sensors and simulator core (pure Python, no rclpy in the core)."""
