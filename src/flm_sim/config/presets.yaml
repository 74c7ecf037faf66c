# Physical presets of the twin (flm_sim.physics.config). SI units. A preset lists only what
# differs from the defaults in flm_sim/physics/config.py, which are Table 1 of the paper with
# steel E = Ec = 200 GPa.
# A preset with a `calibration` block was written by `flm calibrate ... --write-preset NAME`:
# its values are that fit's result, not hand-tuned; tests re-run the fit and compare.
presets:
  nominal:
    description: Table 1 of the paper with nominal steel (E = Ec = 200 GPa), no pretension, the clamp
      on the hub, a first-mode damping ratio 9.6e-4 of the bare link (the paper's joint damping 0.01
      N m s/rad at N = 20).
    link:
      youngs_modulus: 200000000000.0
    cables:
      youngs_modulus: 200000000000.0
      pretension: 0.0
  paper:
    description: preset 'nominal' with E, Ec, T0 fitted to the fundamental frequencies [1.191, 6.244,
      12.466] Hz for [0, 1, 2] pairs
    link:
      youngs_modulus: 61367144189.24588
    cables:
      youngs_modulus: 33353448689.396603
      pretension: 15.303996485172862
    calibration:
      base_preset: nominal
      variant: taut
      segments: 20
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
        link.youngs_modulus: 61367144189.24588
        cables.youngs_modulus: 33353448689.396603
        cables.pretension: 15.303996485172862
      uncertainty_percent:
        E: 1.998758876671008
        Ec: 1.9765468775343742
        T0: 2.8668988590903246
      model_hz:
      - 1.1910000000540186
      - 6.243999999993905
      - 12.465999999997534
      residuals_percent:
      - 4.5355719180406595e-09
      - -9.761080832504376e-11
      - -1.9773072068574038e-11
      converged_segments: 160
      converged_hz:
      - 1.1918391210962656
      - 6.300829835673571
      - 12.471563038217946
