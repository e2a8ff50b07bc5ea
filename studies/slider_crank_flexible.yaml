# Generic-mechanism example: a slider-crank with an elastic connecting rod, the crank at 150 rad/s.
# Crank: a rigid link O (0, 0) -> A (0.05, 0); rod: a flexible aluminium strip A -> B (0.2, 0),
# 4 x 10 mm (4 mm in the plane of motion: EI = 3.73 N m^2, 0.108 kg/m, first pinned-pinned
# bending frequency 410 Hz); slider: 0.1 kg on a horizontal rail through O. Units are SI.
# The rod's mid-span deflection from its pin-to-pin chord (rod_mid_deflection) converges with
# lpm_units as 1/N^2 (tests/test_generic_flex.py: 4, 8, 16 units).
name: slider_crank_flexible
description: Slider-crank with an elastic connecting rod, crank spun up to 150 rad/s, held, and stopped.

mechanism:
  links:
    - name: crank
      start: [0.0, 0.0]
      end: [0.05, 0.0]
      flexible: false
      width: 0.01
      thickness: 0.01
      youngs_modulus: 70.0e9
      density: 2700.0
    - name: rod
      start: [0.05, 0.0]
      end: [0.2, 0.0]
      width: 0.004          # in the plane of motion
      thickness: 0.01
      youngs_modulus: 70.0e9
      density: 2700.0
      lpm_units: 8
      damping: 2.0e-5       # b_R = alpha k_R [s]
      pins: [0.002, 0.002]  # pin hardware at A and B [kg]
  bodies:
    - {name: slider, mass: 0.1, inertia: 1.0e-5, position: [0.2, 0.0]}
  joints:
    - {name: O, type: revolute, body_i: ground, body_j: crank, at: [0.0, 0.0]}
    - {name: A, type: revolute, body_i: crank, body_j: rod, at: [0.05, 0.0]}
    - {name: B, type: revolute, body_i: rod, body_j: slider, at: [0.2, 0.0]}
    - {name: rail, type: prismatic, body_i: ground, body_j: slider, at: [0.2, 0.0], axis: [1.0, 0.0]}
  drivers:
    - {name: motor, joint: O}

gravity: [0.0, -9.81]

# 0.1 s at 1500 rad/s^2 to 150 rad/s, 0.2 s at 150 rad/s (4.8 turns), 0.1 s to rest: 45 rad.
reference:
  start: 0.0
  segments:
    - {target: 45.0, duration: 0.4, hold: 0.05, profile: trapezoidal, accel_fraction: 0.25}

integrator:
  step: 1.0e-4
