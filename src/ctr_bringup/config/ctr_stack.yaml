# Parameters of the whole CTR stack (one file for every node): ctr_launch and
# ctr_stack.launch.py pass it to each node; override single values on the command line
# (ctr_launch policy.controller:=jacobian, or --ros-args -p controller:=jacobian).
# Every parameter at its default (ctr_core.settings and the nodes' PARAMETERS; a test keeps
# them equal); `ros2 param describe` gives each one's unit and range.
# SI units (m, rad, s); frames per REP 103, the robot base is ctr_base (+z along the tubes).

ctr_sim_node:
  ros__parameters:
    robot_file: ""                 # empty: the paper's Table I robot
    rate_hz: 100.0
    visualization_rate_hz: 10.0
    # The paper's noise-induced set: 1 deg encoders, extension via gear ratio 0.001, 0.8 mm
    # tracking. 0 disables each.
    rotation_noise_std: 0.017453292519943295
    extension_noise_std: 1.7453292519943296e-05
    tracking_noise_std: 0.0008
    seed: 0
    initial_joints: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # full extension
    frame_id: ctr_base
    max_extension_step: 0.001      # per substep; a command moves at most substeps times this
    max_rotation_step: 0.08726646259971647
    substeps: 10
    lockstep: false                # true: advance a tick only once its command has come
    lockstep_timeout_s: 1.0        # lockstep: wall time a tick waits before it is missed
    lockstep_stop_s: 0.0           # lockstep: hold at this sim time past the start; 0: never

ctr_trajectory_node:
  ros__parameters:
    path: circle                   # circle | line | waypoints
    center: [0.10, 0.0, 0.25]
    radius: 0.02
    normal: [0.0, 0.0, 1.0]
    start: [0.09, -0.02, 0.22]
    end: [0.11, 0.02, 0.28]
    n_points: 40
    waypoints_file: ""
    period_s: 0.2                  # 20 steps of the 100 Hz controller per goal
    loop: true
    lead_s: 1.0                    # each goal is sent this long before it is due
    frame_id: ctr_base

ctr_policy_node:
  ros__parameters:
    controller: policy             # policy | jacobian
    policy: ego_decay_robust       # a shipped policy (ego_decay_robust | ego_decay) or a directory
    representation: ""             # policy only: required representation; empty: the policy's
    goal_tolerance: 0.001
    goal_distance_limit: ""        # policy only: empty: the policy's own; 0: no limit
    rate_hz: 100.0
    robot_file: ""
    frame_id: ctr_base
    clicked_point_goals: true      # also take goals from /clicked_point (RViz Publish Point)
    lockstep: false                # true: answer every state (beside a lockstep sim)
    measurement_timeout_s: 0.5     # no command after this long without measurements
    gain: 0.5                      # jacobian only: the policy brings its own step limits
    damping: 0.001
    difference_step: 0.05
    max_extension_step: 0.001
    max_rotation_step: 0.08726646259971647
    substeps: 10
