# Generic-mechanism example without motion: a flexible cantilever under a dead tip load, large deflection.
# A steel strip 1 m long, 20 x 2 mm (2 mm in the plane: EI = 200e9 * 0.02 * 0.002^3 / 12 = 2.667 N m^2),
# welded to the ground at its root (a `fixed` joint), loaded at the tip by 8 N downwards:
# P L^2 / EI = 3, where the elastica's tip drops 0.60 L (linear theory: 1.0 L).
# `fbl simulate` solves the static equilibrium along the load path (statics.load_steps) and writes
# the deformed shape; tests/test_generic_flex.py checks it against the elastica. No gravity.
# Units are SI: m, kg, N, rad.
name: cantilever_statics
description: Flexible steel cantilever under a dead tip load (P L^2 / EI = 3), static large deflection.

mechanism:
  links:
    - name: beam
      start: [0.0, 0.0]
      end: [1.0, 0.0]
      width: 0.002           # in the plane of bending
      thickness: 0.02
      youngs_modulus: 200.0e9
      density: 7850.0
      lpm_units: 20
  joints:
    - {name: root, type: fixed, body_i: ground, body_j: beam, at: [0.0, 0.0]}
  points:
    - {name: tip, body: beam, at: [1.0, 0.0]}

statics:
  forces:
    - {name: tip_load, body: beam, at: [1.0, 0.0], value: [0.0, -8.0]}
  load_steps: 10

gravity: [0.0, 0.0]

# A static study has no motion: the reference is not used (a 1 s hold).
reference:
  start: 0.0
  segments:
    - {target: 0.0, duration: 0.0, hold: 1.0, profile: step}
