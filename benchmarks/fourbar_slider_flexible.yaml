# Benchmark study (benchmarks/sweep.py --study benchmarks/fourbar_slider_flexible.yaml): a generic mechanism with four
# flexible-capable links (16 patterns): a crank-rocker four-bar (crank 0.05, coupler 0.18, rocker 0.12 m, ground
# 0.15 m) whose rocker end drives a 0.1 kg slider through a 0.184 m rod; aluminium strips 5 mm (in the plane) x
# 20 mm, 4 LPM units each; one quintic crank turn in 0.5 s, 0.2 s hold, 1 ms step. Units are SI.
name: fourbar_slider_flexible
description: Crank-rocker four-bar driving a slider through a rod; four flexible-capable links (benchmark).
mechanism:
  links:
    - {name: crank, start: [0.0, 0.0], end: [0.0, 0.05], width: 0.005, thickness: 0.02, youngs_modulus: 70.0e9, density: 2700.0, lpm_units: 4, damping: 2.0e-5}
    - {name: coupler, start: [0.0, 0.05], end: [0.166296, 0.118888], width: 0.005, thickness: 0.02, youngs_modulus: 70.0e9, density: 2700.0, lpm_units: 4, damping: 2.0e-5}
    - {name: rocker, start: [0.15, 0.0], end: [0.166296, 0.118888], width: 0.005, thickness: 0.02, youngs_modulus: 70.0e9, density: 2700.0, lpm_units: 4, damping: 2.0e-5}
    - {name: rod, start: [0.166296, 0.118888], end: [0.35, 0.118888], width: 0.005, thickness: 0.02, youngs_modulus: 70.0e9, density: 2700.0, lpm_units: 4, damping: 2.0e-5}
  bodies:
    - {name: slider, mass: 0.1, inertia: 1.0e-5, position: [0.35, 0.118888]}
  joints:
    - {name: O2, type: revolute, body_i: ground, body_j: crank, at: [0.0, 0.0]}
    - {name: A, type: revolute, body_i: crank, body_j: coupler, at: [0.0, 0.05]}
    - {name: B, type: revolute, body_i: coupler, body_j: rocker, at: [0.166296, 0.118888]}
    - {name: O4, type: revolute, body_i: rocker, body_j: ground, at: [0.15, 0.0]}
    - {name: C, type: revolute, body_i: rocker, body_j: rod, at: [0.166296, 0.118888]}
    - {name: D, type: revolute, body_i: rod, body_j: slider, at: [0.35, 0.118888]}
    - {name: rail, type: prismatic, body_i: ground, body_j: slider, at: [0.35, 0.118888], axis: [1.0, 0.0]}
  drivers:
    - {name: motor, joint: O2}
gravity: [0.0, -9.81]
reference:
  start: 0.0
  segments:
    - {target: 6.2831853, duration: 0.5, hold: 0.2, profile: quintic}
integrator:
  step: 1.0e-3
