# Physical presets of the twin (flm_sim.config). SI units. A preset lists only what differs from
# the defaults in flm_sim/config.py, which are Table 1 of the paper with steel E = Ec = 200 GPa.
presets:
  nominal:
    description: >-
      Table 1 of the paper with nominal steel (E = Ec = 200 GPa), no pretension, the clamp on
      the hub, the paper's joint damping 0.01 N m s/rad.
    link: {youngs_modulus: 200.0e+9}
    cables: {youngs_modulus: 200.0e+9, pretension: 0.0}
