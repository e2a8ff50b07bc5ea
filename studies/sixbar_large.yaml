name: sixbar_large
description: >-
  A second six-bar geometry, a third wider and a sixth taller than the thesis's, with a shorter
  coupler: base 0.36 m, coupler 0.12 m, r 0.08 m, r1 0.16 m, crank and rocker 0.2683 m (the
  lengths that close the home toggle). Pattern FFR-RR, the thesis's motor and
  move 0 -> pi/2 -> 0. Masses from the sections (2700 kg/m^3, less the pin holes).

pattern: FFR-RR

links:
  a:
    length: 0.26832815730   # = hypot((base - b) / 2, r + r1) = hypot(0.12, 0.24): closes the home toggle
    thickness: 0.005
    lpm_units: 20
  b:
    length: 0.12
    lpm_units: 16
  c:
    length: 0.26832815730
    thickness: 0.005
    lpm_units: 20
  r:
    length: 0.08
    lpm_units: 16
  r1:
    length: 0.16
    lpm_units: 10

base:
  length: 0.36

reference:
  start: 0.0
  segments:
    - {target: 1.5707963, duration: 0.5, hold: 0.5, profile: quintic}
    - {target: 0.0, duration: 0.5, hold: 0.5, profile: quintic}

integrator:
  step: 7.0e-4
  rho_inf: 0.8
