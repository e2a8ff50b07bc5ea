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

# `fbl control`: a motor on the hub (a torque input replaces the driver), 0 -> 1 rad and back. The rigid arm's
# inertia about the hub is m L^2/3 + hub = 12 kg x 100 m^2/3 + 20 = 420 kg m^2, plus the rotor's
# 0.005 x 100^2 = 50 kg m^2: J = 470 kg m^2. The PD's Kp 470 N m/rad and Kd 470 N m s/rad (on the measured
# rate, filtered at N = 20 1/s: no kick at the step) give the rigid loop wn = sqrt(Kp/J) = 1 rad/s and
# zeta = Kd/(2 sqrt(Kp J)) = 0.5. The designed controller's shaped move and rigid feedforward leave the beam
# less to ring (tests/test_generic_control.py checks the rigid table and the PD against closed forms, the
# tip's ringing against beam theory).
motor:
  gear_ratio: 100.0
  rotor_inertia: 5.0e-3
  torque_limit: 3000.0
  torque_limit_at: output
control:
  joint: hub
  steps:
    - {at: 0.0, target: 1.0}
    - {at: 8.0, target: 0.0}
  duration: 16.0
  command_filter: false
  controllers:
    - {name: pd_hub, type: pd, kp: 470.0, kd: 470.0, derivative_filter: 20.0, derivative_on: measurement,
       gravity_compensation: none}
    - {name: designed, type: designed, target_rise_time: 2.0, bandwidth: 0.5, damping_ratio: 0.9,
       derivative_filter: 200.0, coupler_gain: 0.0, coupler_damping: 0.0, lead_ratio: 1.0, coupler_span: null}
