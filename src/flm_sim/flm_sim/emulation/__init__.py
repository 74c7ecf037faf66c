"""`flm emulate`: the rig's devices (the H54 and the DAQ, their emulators from
flm_driver and flm_sensors) on pseudo-terminals, backed by the twin's physics."""
