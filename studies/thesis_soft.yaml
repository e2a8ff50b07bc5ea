# Thesis study: flexible-link Stephenson six-bar, quarter-turn of the motor and back.
# Numbers resolved from /work/shared/thesis/MECHANISM.md (thesis Table 5.1 vs appendix code).
# Units are SI: m, kg, s, rad, N, Pa.
name: thesis_soft
description: >-
  Thesis six-bar as thesis.yaml but with the appendix's softer second moments
  Ia = L*wm^3/12 (wm = 0.005 m).

# Ambiguity: the thesis name "FFR-RR-" means a and b flexible; one passage says
# "the two longest side links" (a and c). This file takes the name literally: a, b flexible.
pattern: FFR-RR

links:
  # Lengths are pin-to-pin from the appendix kinematic synthesis.
  # Ambiguity: Table 5.1 gives a = c = 0.231 (close to the arc length of the curved
  # crank variant) and swaps r/r1 (0.135/0.068). This file takes the appendix synthesis:
  # straight links, a = c = 0.270/(sin t + cos t) with t = atan(0.135/0.405), r = 0.0675, r1 = 0.135.
  # Masses: the appendix masses (including end bosses and holes) are given explicitly;
  # Table 5.1 rounds them (a 0.060, b 0.036, c 0.060, r 0.021, r1 0.039).
  # Density: Table 5.1's 2700 (the appendix uses 2770); it only matters where `mass` is absent.
  # Second moment: the appendix's Ia = L*wm^3/12 with wm = 0.005 m and L the "length" the code
  # uses for each link: hinge length for a, c, r1; 0.15 for r; 0.01 for the coupler.
  # Ambiguity: this is not a second moment of the w x t strip (that is t*w^3/12 = 3.333e-9);
  # the thesis says stiffness "was reduced to study the impact of flexible beams". This file
  # reproduces the appendix numbers; the physical values are in thesis.yaml.
  # lpm_units: Table 5.1 discretisation (a 20, b 16, c 20, r 16, r1 10).
  # Ambiguity: the appendix code uses more (40 crank, 32 coupler and r1, 16 r); the text says
  # beyond a certain number the result no longer changes. This file takes Table 5.1.
  a:
    length: 0.21345374206   # = 0.0675*sqrt(10), exact synthesis value (see below)
    mass: 0.061852
    second_moment: 2.2234792e-9   # 0.213454 * 0.005**3 / 12
    density: 2700.0
    youngs_modulus: 70.0e9   # appendix comment says "modified"; 70 GPa taken as given
    lpm_units: 20
  b:
    length: 0.135
    mass: 0.0370443
    second_moment: 1.0416667e-10  # 0.01 * 0.005**3 / 12 (appendix L = 1 cm)
    density: 2700.0
    youngs_modulus: 70.0e9
    lpm_units: 16
  c:
    length: 0.21345374206   # = 0.0675*sqrt(10), exact synthesis value (see below)
    mass: 0.061852
    second_moment: 2.2234792e-9   # 0.213454 * 0.005**3 / 12
    density: 2700.0
    youngs_modulus: 70.0e9
    lpm_units: 20
  r:
    length: 0.0675
    mass: 0.0214228
    second_moment: 1.5625e-9      # 0.15 * 0.005**3 / 12 (appendix L = 15 cm)
    density: 2700.0
    youngs_modulus: 70.0e9
    lpm_units: 16
  r1:
    length: 0.135
    mass: 0.0386
    second_moment: 1.40625e-9     # 0.135 * 0.005**3 / 12 (hinge length r0)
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

# Table 5.2 / appendix. Ambiguity: rotor inertia is 5.55 g cm^2 in an appendix comment
# (5.55e-8 kg m^2) but 1e-6 kg m^2 in the code; this file takes the code's 1e-6.
# Back-EMF is off as in the appendix.
motor:
  torque_constant: 18.4e-3
  speed_constant: 54.4543      # 520 rpm/V
  back_emf: false
  inductance: 1.2e-5
  resistance: 1.0
  rotor_inertia: 1.0e-6
  rotor_damping: 0.0
  gear_ratio: 21.0
  rated_power: 24.0
  max_speed: 1884.9556         # 18000 rpm at the rotor
  torque_limit: 0.45           # at the output shaft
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
  # The soft coupler makes leaving the toggle ring hard (peak torque ~10 N m): peak torque
  # 9.60 / 9.93 / 10.09 N m at h = 0.7 / 0.35 / 0.175 ms (FFR-RR), so this study takes 0.175 ms.
  step: 1.75e-4
  rho_inf: 0.8

residual_band: 0.05
