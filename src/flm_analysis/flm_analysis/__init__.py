"""flm_analysis: record, replay and compare bags of the rig and the twin; the ``flm`` command."""
