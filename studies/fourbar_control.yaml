# Generic-mechanism example for `fbl control`: the crank-rocker of studies/fourbar.yaml (O2 (0, 0), A (0, 0.05),
# B (0.166296, 0.118888), O4 (0.15, 0); crank 0.05, coupler 0.18, rocker 0.12, ground 0.15 m) with a flexible
# coupler, a motor on the crank, and the branch check on joint B. Links: aluminium strips 20 mm thick
# out of the plane; crank and rocker 5 mm in the plane (rigid), the coupler 3 mm (EI = 3.15 N m^2, 0.162 kg/m,
# first pinned-pinned bending frequency 214 Hz). The build pose is the crank at 90 deg: the steps' targets are
# crank angles from there. Units are SI: m, kg, s, rad.
name: fourbar_control
description: Crank-rocker four-bar with a flexible coupler, closed loop on the crank angle and on the rocker angle.

mechanism:
  links:
    - {name: crank, start: [0.0, 0.0], end: [0.0, 0.05], flexible: false,
       width: 0.005, thickness: 0.02, youngs_modulus: 70.0e9, density: 2700.0}
    - {name: coupler, start: [0.0, 0.05], end: [0.166296, 0.118888], flexible: true, lpm_units: 4,
       damping: 2.0e-5, width: 0.003, thickness: 0.02, youngs_modulus: 70.0e9, density: 2700.0}
    - {name: rocker, start: [0.15, 0.0], end: [0.166296, 0.118888], flexible: false,
       width: 0.005, thickness: 0.02, youngs_modulus: 70.0e9, density: 2700.0}
  joints:
    - {name: O2, type: revolute, body_i: ground, body_j: crank, at: [0.0, 0.0]}
    - {name: A, type: revolute, body_i: crank, body_j: coupler, at: [0.0, 0.05]}
    - {name: B, type: revolute, body_i: coupler, body_j: rocker, at: [0.166296, 0.118888]}
    - {name: O4, type: revolute, body_i: ground, body_j: rocker, at: [0.15, 0.0]}
  drivers:
    - {name: crank_drive, joint: O2}

gravity: [0.0, -9.81]

# `fbl simulate`: one crank turn with a quintic law.
reference:
  start: 0.0
  segments:
    - {target: 6.2831853, duration: 1.0, hold: 0.2, profile: quintic}

integrator:
  step: 5.0e-4

# `fbl control`: the crank 0 -> 1 rad at 0 s and back at 1 s; the thesis's motor (9.45 N m at the output, the
# rotor's 4.4e-4 kg m^2 reflected, about 4x the mechanism's J), PD on the crank angle, PD on the rocker angle
# (its reference the rigid four-bar's rocker angle at the crank's reference), and the designed controller.
control:
  joint: O2
  sensor: O4_angle
  branch_joint: B
  steps:
    - {at: 0.0, target: 1.0}
    - {at: 1.0, target: 0.0}
  duration: 2.0
  controllers:   # derivative on the measured angle: no kick at the steps
    - {name: pd_crank, type: pd, feedback: actuator, kp: 1.0, kd: 0.04, derivative_filter: 300.0,
       derivative_on: measurement}
    - {name: pd_rocker, type: pd, feedback: coupler, kp: 1.0, kd: 0.04, derivative_filter: 300.0,
       derivative_on: measurement}
    - {name: designed, type: designed, coupler_gain: 0.0, coupler_damping: 0.0, coupler_span: null}
