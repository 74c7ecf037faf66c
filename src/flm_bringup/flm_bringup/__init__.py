"""The rig's bringup: the one plan of nodes behind `flm bringup` and the launch files, the SROS2
policy of who may move the arm, and `flm move` for a running bringup."""
