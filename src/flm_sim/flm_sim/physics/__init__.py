"""The finite-segment model of the link and its analyses: configuration and presets, the
chain and its compiled kernels, modes, buckling, the second pair's place, the hammer test,
the energy check, the lasers' model, the paper's reference numbers. No rclpy."""
