"""Design tools on the model: the linear model (`flm linearize`), input shapers
(`flm shape`), calibration to measured frequencies (`flm calibrate`). No rclpy."""
