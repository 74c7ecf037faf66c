# Physical presets of the twin (flm_sim.physics.config). SI units. A preset lists only what
# differs from the defaults in flm_sim/physics/config.py, which are Table 1 of the paper with
# steel E = Ec = 200 GPa.
# A preset with a `calibration` block was written by `flm calibrate ... --write-preset NAME`:
# its values are that fit's result, not hand-tuned; tests re-run the fit and compare.
presets:
  nominal:
    description: Table 1 of the paper with nominal steel (E = Ec = 200 GPa), no pretension, the clamp
      on the hub, a first-mode damping ratio 9.6e-4 of the bare link (the paper's joint damping
      0.01 N m s/rad at N = 20).
    link:
      youngs_modulus: 200000000000.0
    cables:
      youngs_modulus: 200000000000.0
      pretension: 0.0
  paper:
    description: preset 'nominal' with E, Ec, T0 fitted to the fundamental frequencies [1.191, 6.244,
      12.466] Hz for [0, 1, 2] pairs
    link:
      youngs_modulus: 61367144132.19575
    cables:
      youngs_modulus: 33353448687.470936
      pretension: 15.303996465406332
    calibration:
      base_preset: nominal
      variant: taut
      unknowns:
      - E
      - Ec
      - T0
      measured:
      - pairs: 0
        frequency_hz: 1.191
      - pairs: 1
        frequency_hz: 6.244
      - pairs: 2
        frequency_hz: 12.466
      fitted:
        link.youngs_modulus: 61367144132.19575
        cables.youngs_modulus: 33353448687.470936
        cables.pretension: 15.303996465406332
      uncertainty_percent:
        E: 1.9987582356531592
        Ec: 1.9765468806223523
        T0: 2.866898082603741
      model_hz:
      - 1.1910000000086332
      - 6.244000000017227
      - 12.46599999999402
      residuals_percent:
      - 7.248646127777647e-10
      - 2.758904216193514e-10
      - -4.796163466380676e-11
