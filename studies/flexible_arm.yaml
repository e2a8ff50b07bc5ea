# Generic-mechanism example: a flexible single-link arm on a motor hub, spun up to 6 rad/s and back to rest.
# The beam of Kane, Ryan and Banerjee (J. Guidance 10(2), 1987): L = 10 m, EI = 14000 N m^2,
# 1.2 kg/m, in a horizontal plane (no gravity). Its first clamped-free bending frequency is
# 1.8751^2 sqrt(EI/(rho A L^4)) = 3.80 rad/s, below the spin rate: a linearised model without
# geometric stiffening (centrifugal tension) predicts an unbounded tip deflection; the LPM
# chain in absolute coordinates keeps it, and the tip stays bounded (tests/test_generic_flex.py).
# Units are SI: m, kg, s, rad.
name: flexible_arm
description: Flexible single-link arm (Kane-Ryan-Banerjee beam) on a motor hub, spun up to 6 rad/s and back to rest.

mechanism:
  links:
    - name: arm
      start: [0.0, 0.0]
      end: [10.0, 0.0]
      bending_stiffness: 14000.0   # EI [N m^2]
      mass_per_length: 1.2         # [kg/m]
      lpm_units: 10
      damping: 0.0
      masses:
        - {at: 0.0, mass: 5.0, inertia: 20.0}   # the motor hub, on the arm's root
  joints:
    - {name: hub, type: revolute, body_i: ground, body_j: arm, at: [0.0, 0.0]}
  drivers:
    - {name: motor, joint: hub}      # the hub angle follows the reference (hub held: clamped-free arm)
  points:
    - {name: tip, body: arm, at: [10.0, 0.0]}

gravity: [0.0, 0.0]

# Spin-up and down: a cycloidal move of 60 rad in 20 s, the hub rate (1 - cos(2 pi t / 20 s)) * 3 rad/s
# rising smoothly to 6 rad/s at 10 s and back to rest; above 3.80 rad/s from 5.6 s to 14.4 s.
reference:
  start: 0.0
  segments:
    - {target: 60.0, duration: 20.0, hold: 1.0, profile: cycloidal}

integrator:
  step: 5.0e-3
