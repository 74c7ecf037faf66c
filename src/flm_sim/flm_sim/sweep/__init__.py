"""`flm sweep`: the cases of a study, their evaluation, the engine (in process or on
Dask), the table and the report. No rclpy."""
