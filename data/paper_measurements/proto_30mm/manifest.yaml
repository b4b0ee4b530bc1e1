format: microwalk-measurements/1
robot: proto_30mm
surface: wood
description: >
  The 30 mm prototype's measured speed ranges (Robot Velocity): 2.2-4.1 mm/s at 15 V and
  12-26 mm/s at 60 V amplitude, 1400 Hz square wave. Values are the range centres, spreads
  the half-widths. The paper notes the power cord influenced these measurements.
