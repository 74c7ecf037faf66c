"""flm_driver: the DYNAMIXEL PRO H54 hub of the rig, and the hub interface contract."""

__version__ = "0.1.0"
