# planner_scp node parameters (ROS 2 params-file format).
#   ros2 run planner_scp planner_scp --ros-args --params-file config/planner_scp.yaml
# The node loads this shipped file first on its own; a --params-file you pass overrides it.
# Every value is changeable at run time (ros2 param set / rcl_interfaces SetParameters); a bad
# value is rejected with the reason. The code defaults (planner_scp/node_logic.py PARAMETERS)
# are the same values; test_node_logic checks that they agree.
planner_scp:
  ros__parameters:
    environment: iss              # iss | granite | path to an environment YAML
    # GuSTO / OSQP
    max_iterations: 20            # SCP iteration limit (flight 2020: 20)
    osqp_max_iter: 4000           # ADMM iterations per QP
    osqp_eps_abs: 1.0e-4          # the core's default: ADMM to 1e-4, then solution polishing
    osqp_eps_rel: 1.0e-4
    convergence_tolerance: 1.0e-3 # accepted SCP step (scaled max-norm) that counts as converged
    dual_warm_start: true         # first QP: multipliers estimated from the guess (false: zero, as flown)
    dual_restart: true            # re-estimate them after each accepted SCP step
    equality_start: true          # first QP from the guess's equality-constrained Newton point...
    equality_start_max_knots: 200 # ...where N <= this (beyond it the start stops paying)
    # discretisation and horizon
    num_knots: 100                # N intervals; 0 = ceil(horizon / time_step_s)
    time_step_s: 0.2              # used when num_knots is 0
    horizon_rule: auto            # auto: horizon_margin x trapezoid time (>= 5 s) | fixed: horizon_s
    horizon_s: 20.0
    horizon_margin: 1.5
    # warm start
    initial_guess: auto           # auto (best-scoring of nn, geometric path, cold) | cold (as flown) | nn (paper's MLP) | nn_set
    model_path: ""                # empty: the model shipped in the package for that kind (either architecture)
    # how close the trajectory must end to the goal
    goal_tolerance_pos: 0.01      # m
    goal_tolerance_att: 0.01      # rad
    # robot and keep-out margin
    robot_radius: 0.26            # m
    clearance: 0.05               # m beyond the radius
    # Astrobee Plan-goal fields, pushed by the choreographer before each plan
    faceforward: false            # reported only: SCP plans holonomic motions
    desired_vel: 0.2              # m/s      (ISS nominal flight mode)
    desired_accel: 0.0175         # m/s^2    force limit = mass x desired_accel
    desired_omega: 0.1745         # rad/s
    desired_alpha: 0.1745         # rad/s^2  moment limit = min(J) x desired_alpha
    desired_rate: 1.0             # Hz, minimum setpoint rate of the returned segment
    max_time: 10.0                # s, time budget of one plan (0 = none)
