# The paper's 30 mm prototype: double-beam legs joined at the foot, unimorph PZT on one beam.
format: microwalk-robot/1
name: proto_30mm
description: 30 mm centimeter-scale prototype (Qu, Teeple & Oldham), 379 mg, six legs, 1400 Hz drive
mass:
  total:        {value: 379, unit: mg, source: "Table 2: mass 379 mg"}
  leg_beam:     {value: 32, unit: mg, source: "derived: two PLA beams 9.4x2.2x0.59 mm (Table 2) at 80 % infill (24 mg) plus the 11x0.95x0.12 mm PZT strip (9.8 mg)"}
  foot:         {value: 7, unit: mg, source: "derived: 1.4x1.4x3.4 mm PLA foot (Table 2) at 80 % infill"}
chassis:
  size:         {value: [11.2, 16.5, 0.59], unit: mm, source: "Table 2 body length 16.5 mm and thickness 0.59 mm; width derived from the 3.0 cm span minus two 9.4 mm legs"}
legs:
  pairs: 3
  lateral:      {value: 15.0, unit: mm, source: "derived: half the 11.2 mm body width plus the 9.4 mm leg"}
  forward:      {value: [6.6, 0.0, -6.6], unit: mm, source: "assumed: legs 1.6 mm inside the 16.5 mm body ends, middle pair centred"}
  depth:        {value: 3.1, unit: mm, source: "derived: 3.4 mm foot (Table 2) below the body mid-plane"}
  first_mode_stiffness:
    value: [77.4e3, 77.4e3, 77.4e3, 77.4e3, 77.4e3, 77.4e3]
    unit: kN/m/kg
    source: "assumed: the paper drives the 30 mm robot at 1400 Hz 'near the legs' resonant frequencies' without stating them; first mode at 1400 Hz (k = (2 pi 1400)^2)"
  first_mode_damping:
    value: [2800, 2800, 2800, 2800, 2800, 2800]
    unit: Ns/m/kg
    source: "assumed: the 80 mm legs' mean damping ratio 0.16 (Table 3) at 1400 Hz"
  higher_modes: {value: beam_theory, source: "assumed: Euler-Bernoulli frequency ratio, first mode's damping ratio"}
  foot_clearance: {value: [0, 0, 0, 0, 0, 0], unit: um, source: "assumed: no fabrication offsets stated"}
actuator:
  laminate:  # the actuated beam of each double leg, bottom layer up: its PLA beam, the unimorph strip on it
    length:    {value: 9.4, unit: mm, source: "Table 2: leg length (the strip's 1.6 mm beyond it sits on the body)"}
    width:     {value: [2.2, 0.95], unit: mm, source: "Table 2: leg width 2.2 mm; piezoelectric strip 11x0.95x0.12 mm"}
    thickness: {value: [0.59, 0.12], unit: mm, source: "Table 2: leg thickness 0.59 mm; strip 0.12 mm"}
    modulus:   {value: [3.5, 62], unit: GPa, source: "assumed: bulk PLA ~3.5 GPa; PZT-5A ceramic Y11 ~62 GPa (typical datasheet)"}
    d31:       {value: [0, -190], unit: pm/V, source: "assumed: PZT-5A strip, d31 ~ -190 pm/V (typical datasheet); PLA passive"}
    passive_beams: {value: 1, source: "Fig. 3 / Detailed Prototype Design: two beams joined at one foot, the other left unactuated"}
  vertical_over_forward: {value: 10, unit: "1", source: "assumed: the 80 mm robot's measured ratio (Fig. 12)"}
  forward_sign:  {value: 1, unit: "1", source: "assumed, as for the 80 mm robot"}
air_drag:        {value: 1.3e-4, unit: kg/m, source: "derived: 0.5 rho_air C_d A with C_d = 1.2 and the 11.2x16.5 mm body; the paper considers air damping for this robot"}
variation:
  stiffness_rel_std: {value: 0.05, unit: "1", source: "assumed, as for the 80 mm robot"}
  damping_rel_std:   {value: 0.10, unit: "1", source: "assumed, as for the 80 mm robot"}
  gain_rel_std:      {value: 0.10, unit: "1", source: "assumed, as for the 80 mm robot"}
nominal_drive:
  frequency:   {value: 1400, unit: Hz, source: "Table 2 text: 1400 Hz square wave"}
  amplitude:   {value: 15, unit: V, source: "30 V peak-to-peak square wave"}
time_step:     {value: 10, unit: us, source: "derived: forward speed against a 1 us run: at 15 V the nominal robot within 0.1 % at 10 and 5 us (test_physics.py::test_speed_converges_in_the_time_step); at 60 V over 30 s the mean of four robots -0.4 % at 10 us, +0.5 % at 20 us (test_30mm_chaotic_drive_converges_over_a_long_window). Single robots scatter by about 1 % (the flight is irregular). bench/speed.py steps it at 20 us; 10 us keeps a margin for the 60 V drive and the ROS simulator"}
fast_time_step:   # what simulate and sweep run at unless --dt is given
  longest:          {value: 20, unit: us, source: "derived: at 1400 Hz / 15 V the mean of four robots -0.8 % from a 1 us run, each within 1.7 % (test_physics.py::test_30mm_robot_converges_at_the_benchmark_step); at 60 V +0.5 % over 30 s (test_30mm_chaotic_drive_converges_over_a_long_window records it)"}
  steps_per_period: {value: 35, unit: "1", source: "derived: 20 us at 1400 Hz (35.7 steps a period)"}
