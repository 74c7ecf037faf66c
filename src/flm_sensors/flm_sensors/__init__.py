"""flm_sensors: the two opto-NCDT 1402 lasers and the servo trigger, sampled by the DAQ."""
