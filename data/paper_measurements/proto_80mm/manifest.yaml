format: microwalk-measurements/1
robot: proto_80mm
surface: wood
description: >
  What the paper reports as measured for the 80 mm prototype (data/paper_facts.yaml):
  "velocities ... near the legs' resonant frequencies are measured to be around 3 mm/s"
  (110-140 Hz, 30 V, wood), and Fig. 13's experimental range 2.5-4.5 mm/s at 120 Hz.
  Spreads are the half-widths of those ranges.
