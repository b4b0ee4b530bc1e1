# Parameters of the simulator node: ros2 run microwalk_ros simulator --ros-args --params-file config/simulator.yaml
microwalk_simulator:
  ros__parameters:
    robot: proto_80mm          # config name or robot YAML path
    surface: wood
    payload_ratio: 1.0         # total mass / robot mass
    dofs: 5dof                 # 5dof or 3dof
    n_modes: 2
    time_step: 0.0             # s; 0 = the robot config's converged step
    seed: -1                   # Monte Carlo leg variant; -1 = nominal
    publish_rate: 1000.0       # Hz
    real_time_factor: 1.0      # 0 = as fast as possible
    foot_twist_rate: 100.0     # Hz
    marker_rate: 30.0          # Hz
    max_voltage: 200.0         # V, commands beyond are rejected
