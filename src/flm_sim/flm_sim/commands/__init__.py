"""flm_sim's `flm` verbs, one module a verb family, each loaded only when its verb
runs (the `flm.verbs` entry points of setup.py)."""
