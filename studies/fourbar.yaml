# Generic-mechanism example: a rigid crank-rocker four-bar given body by body.
# Grashof: shortest + longest = 0.05 + 0.18 <= 0.15 + 0.12, shortest link is the crank,
# so the crank turns fully while the rocker oscillates. Units are SI: m, kg, s, rad.
# Bodies are aluminium strips 0.02 x 0.005 m (0.27 kg/m); inertia = m L^2 / 12.
# Initial pose: crank vertical (90 deg); B solved from |AB| = 0.18, |O4 B| = 0.12.
name: fourbar
description: Rigid crank-rocker four-bar driven one full crank turn (generic mechanism form).

mechanism:
  bodies:
    - name: crank        # O2 (0, 0) -> A (0, 0.05)
      mass: 0.0135
      inertia: 2.8125e-6
      position: [0.0, 0.025]
      angle: 1.5707963
    - name: coupler      # A (0, 0.05) -> B (0.166296, 0.118888)
      mass: 0.0486
      inertia: 1.3122e-4
      position: [0.083148, 0.084444]
      angle: 0.3927311
    - name: rocker       # O4 (0.15, 0) -> B (0.166296, 0.118888)
      mass: 0.0324
      inertia: 3.888e-5
      position: [0.158148, 0.059444]
      angle: 1.4345745
  joints:
    - {name: O2, type: revolute, body_i: ground, body_j: crank, at: [0.0, 0.0]}
    - {name: A, type: revolute, body_i: crank, body_j: coupler, at: [0.0, 0.05]}
    - {name: B, type: revolute, body_i: coupler, body_j: rocker, at: [0.166296, 0.118888]}
    - {name: O4, type: revolute, body_i: rocker, body_j: ground, at: [0.15, 0.0]}
  # The driver prescribes joint O2's coordinate along `reference` below
  # (reference angle 0 = the initial pose given here).
  drivers:
    - {name: crank_drive, joint: O2}

gravity: [0.0, -9.81]

# One full crank revolution with a quintic law, then a short dwell.
reference:
  start: 0.0
  segments:
    - {target: 6.2831853, duration: 1.0, hold: 0.2, profile: quintic}

integrator:
  step: 1.0e-3
