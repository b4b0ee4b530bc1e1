# The paper's 80 mm prototype: PLA frame, six single-beam legs with misaligned bimorph PZT.
# Every parameter: value, unit, source (paper table or sentence, "derived", or "assumed" + reason).
format: microwalk-robot/1
name: proto_80mm
description: 80 mm centimeter-scale prototype (Qu, Teeple & Oldham), 4.4 g, six legs, tripod gait
mass:
  total:        {value: 4.4, unit: g, source: "Table 2: mass 4.4 g"}
  foot:         {value: 0.08, unit: g, source: "assumed: 4.7x4.7 mm foot (Table 2) printed as a thin-walled post; a solid 10.7 mm post (0.29 g each) would leave too little for the chassis"}
chassis:
  size:         {value: [16.0, 36.4, 2.0], unit: mm, source: "Table 2 body length 36.4 mm and thickness 2.0 mm; width 16 mm assumed from the 7 cm overall span minus two 27.9 mm legs"}
legs:
  pairs: 3
  beam:  # the leg's mass, rho A L over its layers: the PLA frame and the bimorph strip bonded on it
    length:     {value: 27.9, unit: mm, source: "Table 2: leg length"}
    width:      {value: [3.5, 3.2], unit: mm, source: "Table 2: leg width 3.5 mm; piezoelectric strip 31.8x3.2x0.48 mm"}
    thickness:  {value: [2.0, 0.48], unit: mm, source: "Table 2: leg thickness 2.0 mm; strip 0.48 mm"}
    density:    {value: [0.62, 7.8], unit: g/cm^3, source: "assumed: PLA (1.24 g/cm^3) printed at 50 % infill; PZT ceramic 7.8 g/cm^3 (typical of PZT-5A/5H datasheets). The strip's 3.9 mm beyond the leg sits on the body, counted in the chassis"}
  lateral:      {value: 35.9, unit: mm, source: "derived: half the assumed 16 mm body width plus the 27.9 mm leg length (Table 2)"}
  forward:      {value: [15.5, 0.0, -15.5], unit: mm, source: "assumed: front and rear legs 2.7 mm inside the 36.4 mm body ends, middle pair at the centre (Fig. 3)"}
  depth:        {value: 9.7, unit: mm, source: "derived: 10.7 mm foot (Table 2) below the 2 mm body's mid-plane, minus 1 mm"}
  first_mode_stiffness:
    value: [752.0, 752.0, 678.0, 740.0, 1195.0, 645.0]
    spread: [0.4, 1.9, 0.2, 0.1, 0.2, 0.1]
    unit: kN/m/kg
    source: "Table 3 (legs 1-6, normalised by effective mass)"
  first_mode_damping:
    value: [276, 358, 151, 207, 465, 188]
    spread: [4, 6, 7, 6, 7, 6]
    unit: Ns/m/kg
    source: "Table 3"
  higher_modes: {value: beam_theory, source: "assumed: the paper uses two modes but does not state the second; its frequency follows Euler-Bernoulli ratios of the leg with its foot, its damping ratio equals the first mode's"}
  forward_frequency_ratio:  # the legs' forward (width) bending frequencies over their vertical (thickness) ones
    value: 1.39
    unit: "1"
    bounds:
      value: [1.0, 1.75]
      source: "the PLA frame alone bends at width / thickness = 3.5 / 2.0 = 1.75 times its thickness frequency; the bonded PZT strip (E ~60 GPa against ~3.5 GPa for PLA) stiffens the direction it lies across more (1.64 for a strip flat on the frame's face, by transformed sections); where the misaligned strip sits (Fig. 3) is not stated, down to 1.0 (as stiff forward as vertically)"
    source: "identified: microwalk identify proto_80mm --param legs.forward_frequency_ratio=1.0:1.75 --train speed_80mm_wood_near_resonance (Fig. 9's ~3 mm/s at 110-140 Hz, data/paper_facts.yaml): 1.391; the training check holds over [1.344, 1.463], edges to within 0.0037 (apart from it, also at 1.0 of the values tried). Every other paper check is a prediction (microwalk facts)"
  principal_axis_tilt:  # the legs' principal bending axes turned from the body's y and z (an oblique section)
    value: 0
    unit: deg
    bounds:
      value: [-5.7, 5.7]
      source: "derived: Fig. 12's free z/y of 10. At a leg's vertical resonance its vertical modes move the foot forward by tan(tilt) of their rise, a quarter cycle out of phase with the forward modes, which cannot cancel it: the free z/y reaches 10 only for |tilt| < atan(1/10) = 5.7 deg (loading fails beyond, naming the leg)"
    source: "assumed: the paper does not say where the misaligned strip sits on the leg (Fig. 3), so not how oblique the section is; 0, each mode family along its own axis"
  foot_clearance:
    value: [0, 150, 0, 0, 150, 0]
    unit: um
    source: "derived: the paper measured that only four feet carry the unloaded robot and more join under payload (Fig. 11 text). The middle feet (legs 2, 5) sit 150 um above the others: between the four-feet static sag of the unloaded robot (97 um, with the middle leg's own hang) and at mass ratio 2 (177 um), from this model's statics (the check unloaded_feet_in_contact: microwalk facts --check unloaded_feet_in_contact)"
actuator:
  calibration:
    free_vertical_amplitude: {value: 166, unit: um, source: "'the 80 mm prototype with 60 V input has a vertical deflection of about 166 um near resonance' (60 V peak-to-peak = 30 V amplitude square wave; read as the zero-to-peak amplitude of a held leg)"}
    amplitude:    {value: 30, unit: V, source: "Detailed Prototype Design: 60 V peak-to-peak square wave"}
  vertical_over_forward: {value: 10, unit: "1", source: "Fig. 12: 'average ratio is 10 from measurement': the free foot's vertical over forward amplitude, each leg at its resonance; each leg's forward actuation is identified from it (microwalk robot prints it)"}
  forward_sign:  {value: 1, unit: "1", source: "assumed: forward and vertical actuation of the same sign, so the foot moves rearward as it moves down and the robot walks forward (+y) as observed"}
air_drag:        {value: 0.0, unit: kg/m, source: "Robot Body Motion: 'air damping is negligible' for the 80 mm prototype"}
variation:
  stiffness_rel_std: {value: 0.05, unit: "1", source: "assumed: 'leg parameters distributed according to the variability in the motion of experimentally observed legs'; 5 % is a quarter of the Table 3 leg-to-leg spread (645-1195 kN/m/kg) about each leg"}
  damping_rel_std:   {value: 0.10, unit: "1", source: "assumed: same reasoning, damping is less repeatable than stiffness"}
  gain_rel_std:      {value: 0.10, unit: "1", source: "assumed: 'randomly generated ... motion amplitudes'; 10 % amplitude spread"}
nominal_drive:
  frequency:   {value: 130, unit: Hz, source: "Robot Velocity: 110-140 Hz studied; 130 Hz in Fig. 11"}
  amplitude:   {value: 30, unit: V, source: "Detailed Prototype Design"}
time_step:     {value: 20, unit: us, source: "derived: forward speed against a 1 us run over 3 s for the nominal robot and 24 leg variants: at 130 Hz / 30 V within -0.0..+0.7 % (the mean +0.1 %), at 110 Hz within +0.1..+0.5 % (bench/convergence.py, which compares studies.conditions.batch_speeds at each step against 1 us); the 130 Hz batch of 256 robots is within 2 % or 0.01 mm/s for 255 at 80 us, the 110 Hz batch for all at 80 us (docs/benchmarks.md). 20 us keeps a margin for the ROS simulator, which publishes at 1 kHz. Near-stalled drives (140 Hz / 30 V, 0.22 mm/s; 130 Hz at payload ratio 1.5, 0.06 mm/s) scatter by a few um/s at any step"}
fast_time_step:   # what simulate and sweep run at unless --dt is given
  longest:          {value: 100, unit: us, source: "derived: at 110 Hz / 30 V five robots within 2 % of a 1 us run at 100 us (at 120 us up to +6 %; test_physics.py::test_110hz_drive_converges_at_the_batch_benchmark_step, bench/convergence.py)"}
  steps_per_period: {value: 96, unit: "1", source: "derived: 80 us at 130 Hz (96 steps a period) keeps five robots within 2 % or 0.01 mm/s of 1 us and their mean within 0.5 % (test_physics.py::test_nominal_drive_converges_at_the_batch_benchmark_step); faster drives get as many steps a period (test_physics.py::test_the_default_fast_step_converges_at_faster_drives)"}
