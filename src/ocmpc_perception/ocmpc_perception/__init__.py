"""ocmpc_perception: seeing. Pure cores (codec, camera model, ...) plus thin rclpy nodes."""
