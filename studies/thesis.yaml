# Thesis study: flexible-link Stephenson six-bar, quarter-turn of the motor and back.
# Numbers resolved in docs/thesis.md (thesis Table 5.1 vs appendix code).
# Units are SI: m, kg, s, rad, N, Pa.
name: thesis
description: >-
  Thesis six-bar (straight links), pattern FFR-RR, quintic 0 -> pi/2 -> 0 with
  physical in-plane stiffness t*w^3/12.

# Ambiguity: the thesis name "FFR-RR-" means a and b flexible; one passage says
# "the two longest side links" (a and c). This file takes the name literally: a, b flexible.
pattern: FFR-RR

links:
  # Lengths are pin-to-pin from the appendix kinematic synthesis.
  # a = c are given to 11 digits on purpose (docs/thesis.md#geometry-table-51-vs-appendix): the rounded 0.213454 leaves a 2.6e-7 m
  # closure gap at the home (toggle) pose, which the stiff r1 spring turns into a ~2.7 N preload.
  # Ambiguity: Table 5.1 gives a = c = 0.231 (close to the arc length of the curved
  # crank variant) and swaps r/r1 (0.135/0.068). This file takes the appendix synthesis:
  # straight links, a = c = 0.270/(sin t + cos t) with t = atan(0.135/0.405), r = 0.0675, r1 = 0.135.
  # Masses: the appendix masses (including end bosses and holes) are given explicitly;
  # Table 5.1 rounds them (a 0.060, b 0.036, c 0.060, r 0.021, r1 0.039).
  # Rigid builds: none given (the thesis gives a link one section whether rigid or flexible), so a
  # link weighs the same either way and the sweep's rigid_mass counts the mass of the links that
  # must be built rigid. A stiffer, heavier rigid build goes in a link's `rigid:` block, e.g.
  # `rigid: {thickness: 0.01}` (mass scales with the section) or `rigid: {mass: 0.09}`.
  # Density: Table 5.1's 2700 (the appendix uses 2770); it only matters where `mass` is absent.
  # Second moment: omitted, so the physical in-plane value t*w^3/12 = 3.333e-9 m^4 is used
  # (EI = 233 N m^2). Ambiguity: the appendix computes a much softer L*t^3/12; see thesis_soft.yaml.
  # lpm_units: Table 5.1 discretisation (a 20, b 16, c 20, r 16, r1 10).
  # Ambiguity: the appendix code uses more (40 crank, 32 coupler and r1, 16 r); the text says
  # beyond a certain number the result no longer changes. This file takes Table 5.1.
  a:
    length: 0.21345374206   # = 0.0675*sqrt(10), exact synthesis value (see below)
    mass: 0.061852
    density: 2700.0
    youngs_modulus: 70.0e9   # appendix comment says "modified"; 70 GPa taken as given
    lpm_units: 20
  b:
    length: 0.135
    mass: 0.0370443
    density: 2700.0
    youngs_modulus: 70.0e9
    lpm_units: 16
  c:
    length: 0.21345374206   # = 0.0675*sqrt(10), exact synthesis value (see below)
    mass: 0.061852
    density: 2700.0
    youngs_modulus: 70.0e9
    lpm_units: 20
  r:
    length: 0.0675
    mass: 0.0214228
    density: 2700.0
    youngs_modulus: 70.0e9
    lpm_units: 16
  r1:
    length: 0.135
    mass: 0.0386
    density: 2700.0
    youngs_modulus: 70.0e9
    lpm_units: 10

base:
  length: 0.27

# Joint hardware (appendix): A, C, M ride on the coupler b, R on the tip of r.
pins:
  A: 0.0015664
  C: 0.0015664
  R: 0.0015664
  M: 0.0109648

# Ambiguity: the thesis writes "10e7 N/m" and "10e5 N/(m/s)", which read literally are
# 1e8 and 1e6; the text also writes them as 1e7 and 1e5. This study takes 1e7 / 1e5.
r1_spring:
  stiffness: 1.0e7
  damping: 1.0e5

# LPM damping constant alpha (appendix "dc"), b_R = alpha * k_R (thesis eq. 3.10).
lpm_damping: 2.5781e-5

# The mechanism stands vertically; gravity along -y.
gravity: [0.0, -9.81]

# Table 5.2 / appendix (docs/thesis.md#motor-and-gearbox-table-52).
# Rotor inertia: the appendix code uses 1e-6 kg m^2; its comment says 5.55 g cm^2, which is
# 5.55e-7 kg m^2 (1 g cm^2 = 1e-7 kg m^2). This file takes the code's 1e-6, the value the thesis
# simulated with (as it takes the code's Ra = 1 ohm and La = 1.2e-5 H). The 5.55e-7 belongs to the
# data-sheet motor of the appendix comments (Ra 3.69 ohm, La 0.231 mH): Ra J / Kt^2 = 3.69 *
# 5.55e-7 / 18.4e-3^2 = 6.05 ms is the 6.07 ms "motor time constant", and Ra / Kt^2 is the
# comment's 104 rpm/mNm speed/torque gradient. Reflected to the output: J N^2 = 4.4e-4 kg m^2.
# Back-EMF is off in the closed-loop motor model as in the appendix; motor sizing always counts it.
# Ambiguity: "Max. torque 0.45 N m" does not say where it applies. It matches the motor's own stall
# torque at its shaft with the code's Ra (Kt * 24 V / 1 ohm = 0.442 N m), and the appendix comment
# "max continuous torq = 15.4e-3 Nm" is a motor-shaft figure: this file reads both at the motor
# shaft, i.e. 0.45 * 21 = 9.45 N m peak and 0.32 N m continuous at the output. The other reading,
# 0.45 N m at the output shaft, is `torque_limit_at: output`; `fbl sweep` shows the torque over
# the limit under both readings (torque_over_limit_output_reading / _shaft_reading).
# Gear efficiency: not given; 1.0 (no losses) is taken. Supply voltage: the thesis states none (PWM
# through an H-bridge); 24 V is taken, docs/thesis.md#motor-and-gearbox-table-52's reading of the 24 W motor
# (520 rpm/V x 24 V = 12480 rpm no-load, inside the 18000 rpm maximum).
motor:
  torque_constant: 18.4e-3
  speed_constant: 54.4543      # 520 rpm/V
  back_emf: false
  inductance: 1.2e-5
  resistance: 1.0
  rotor_inertia: 1.0e-6
  rotor_damping: 0.0
  gear_ratio: 21.0
  gear_efficiency: 1.0
  rated_power: 24.0
  max_speed: 1884.9556         # 18000 rpm at the rotor
  supply_voltage: 24.0
  torque_limit: 0.45
  torque_limit_at: motor_shaft
  continuous_torque: 15.4e-3   # at the motor shaft (appendix comment)
  torque_filter_time_constant: 6.07e-3

# Ambiguity: the thesis reference is "two steps" 0 -> 1.57 rad and back, with no stated
# timing. This file takes smooth quintic moves of 0.5 s, each followed by a 0.5 s hold.
reference:
  start: 0.0
  segments:
    - {target: 1.5707963, duration: 0.5, hold: 0.5, profile: quintic}
    - {target: 0.0, duration: 0.5, hold: 0.5, profile: quintic}

# The thesis used ode23t; this tool uses generalized-alpha with a fixed 1 ms step.
integrator:
  # 0.7 ms with rho_inf 0.8 puts the peak driving torque within 1 % of its converged value
  # (0.72 % for FFF-RR at N = 20 against a 4x smaller step; benchmarks/simulate.py)
  step: 7.0e-4
  rho_inf: 0.8

residual_band: 0.05

# The closed loop over an uncertain plant (`fbl control studies/thesis.yaml --uncertainty`): 200 seeded
# Monte Carlo plants for the designed controller, each drawn from these ranges (issue 14's set). The
# controller (feedforward, gravity tables, gains) is built once on the nominal study above; only the
# plant changes: E of links a, b, c together +-30 %, the r1 spring 1e5-1e7 N/m (log-uniform), the
# motor's torque filter time constant and rotor inertia +-50 %, the torque constant +-20 % (the plant
# gets that factor times the torque the controller asks for), a 0-50 g payload at the coupler's middle
# and a 0-3 ms measurement delay.
control:
  uncertainty:
    method: monte_carlo
    samples: 200
    seed: 0
    controllers: [designed]
    fields:
      - {paths: [links.a.youngs_modulus, links.b.youngs_modulus, links.c.youngs_modulus], low: 0.7, high: 1.3, factor: true}
      - {paths: [r1_spring.stiffness], low: 1.0e+5, high: 1.0e+7, distribution: log_uniform}
      - {paths: [motor.torque_filter_time_constant], low: 0.5, high: 1.5, factor: true}
      - {paths: [motor.rotor_inertia], low: 0.5, high: 1.5, factor: true}
    payloads:
      - {link: b, at: 0.5, mass: {low: 0.0, high: 0.05}}
    torque_constant_factor: {low: 0.8, high: 1.2}
    measurement_delay: {low: 0.0, high: 0.003}
