"""The ground floor of flm: the interface contract, parameter tables and their ROS side, node
helpers, QoS, clocks, CDR and message templates, and bag writing (MCAP and sqlite3)."""
