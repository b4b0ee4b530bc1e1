# The paper's sample micromachined robot (Table 2; not simulated in the paper).
format: microwalk-robot/1
name: mm_scale
description: millimeter-scale thin-film PZT robot with 30 legs (Table 2), 2.1 mg unloaded
mass:
  total:        {value: 2.1, unit: mg, source: "Table 2: 2.1 mg unloaded"}
  leg_beam:     {value: 0.012, unit: mg, source: "derived: parylene/silicon leg 0.95 mm x 130 um x 30 um (Table 2, mid width) at 2.33 g/cm^3 ~ 8.6 ug, plus thin-film PZT and electrodes"}
  foot:         {value: 0.004, unit: mg, source: "derived: 150x150x70 um foot (Table 2) at 2.33 g/cm^3 would be 3.7 ug"}
chassis:
  size:         {value: [2.0, 10.0, 0.03], unit: mm, source: "Table 2 body length 10 mm and thickness 30 um; width assumed 2 mm"}
legs:
  pairs: 15
  lateral:      {value: 1.95, unit: mm, source: "derived: half the assumed 2 mm width plus the 0.95 mm leg"}
  forward:      {value: [4.55, 3.9, 3.25, 2.6, 1.95, 1.3, 0.65, 0.0, -0.65, -1.3, -1.95, -2.6, -3.25, -3.9, -4.55], unit: mm, source: "assumed: 15 pairs evenly along the 10 mm body"}
  depth:        {value: 0.07, unit: mm, source: "derived: 70 um foot (Table 2)"}
  first_mode_stiffness:
    value: 2.0e6
    unit: kN/m/kg
    source: "assumed: thin-film PZT legs of [11] resonate near 10 kHz, 7.1 kHz with the foot mass: k = (2 pi 7.1 kHz)^2"
  first_mode_damping:
    value: 4500
    unit: Ns/m/kg
    source: "assumed: damping ratio 0.05 (squeeze-film and air damping of a lighter structure)"
  higher_modes: {value: beam_theory, source: "assumed: Euler-Bernoulli frequency ratio"}
  foot_clearance: {value: 0, unit: um, source: "assumed: no offsets"}
actuator:
  gain:          {value: 400, unit: m/s^2/V, source: "assumed: ~2 um static tip deflection at 10 V for thin-film PZT legs of [11]: gain = 2 um x k / 10 V"}
  vertical_over_forward: {value: 3, unit: "1", source: "assumed: legs designed with 2DOF in series (Fig. 2b) have comparable in-plane and vertical motion"}
  forward_sign:  {value: 1, unit: "1", source: "assumed, as for the prototypes"}
air_drag:        {value: 6e-7, unit: kg/m, source: "derived: 0.5 rho_air C_d A with C_d = 1.2, 2x10 mm body"}
variation:
  stiffness_rel_std: {value: 0.05, unit: "1", source: "assumed"}
  damping_rel_std:   {value: 0.10, unit: "1", source: "assumed"}
  gain_rel_std:      {value: 0.10, unit: "1", source: "assumed"}
nominal_drive:
  frequency:   {value: 7000, unit: Hz, source: "assumed: near the assumed first leg resonance"}
  amplitude:   {value: 10, unit: V, source: "assumed: thin-film PZT drive"}
time_step:     {value: 1, unit: us, source: "assumed: 140 steps per drive period; checked (python bench/convergence.py --robot mm_scale --duration 6 --variants 3): against 0.5 us every robot within 1.3 %, against 0.25 us the mean -1.3 %, three of the four within 2 % (the worst -2.1 %)"}
