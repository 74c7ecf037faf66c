"""flm_sim: the finite-segment twin of the cable-stiffened link and the paper's analyses."""
