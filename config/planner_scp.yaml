# planner_scp node parameters (ROS 2 params-file format).
#   ros2 run planner_scp planner_scp --ros-args --params-file config/planner_scp.yaml
# The node loads this shipped file first on its own; a --params-file you pass overrides it.
# Every value is changeable at run time (ros2 param set / rcl_interfaces SetParameters); a bad
# value is rejected with the reason. Written from the schema in planner_scp/ros/params.py
# (python -m planner_scp.ros.params > config/planner_scp.yaml): change the schema, not this file.
planner_scp:
  ros__parameters:
    environment: iss                # workspace and robot: 'iss', 'granite' or a path to an environment YAML file
    # GuSTO / OSQP
    max_iterations: 20              # SCP (GuSTO outer) iteration limit
    osqp_max_iter: 1000             # OSQP ADMM iteration limit per QP
    osqp_eps_abs: 0.0001            # OSQP absolute tolerance (solutions are polished)
    osqp_eps_rel: 0.0001            # OSQP relative tolerance
    osqp_fallback: ""               # a QP OSQP leaves at osqp_max_iter is solved again by: '' (nothing) or 'clarabel' (interior point, extra ipm)
    convergence_tolerance: 0.001    # accepted SCP step (scaled max-norm) that counts as converged
    dual_warm_start: true           # first QP: OSQP multipliers estimated from the initial guess (false: zero, as flown)
    dual_restart: true              # after an accepted SCP step: multipliers re-estimated for the new linearisation
    equality_start: true            # first QP: the guess's Newton point (the QP solved by dual active-set steps) is a start candidate (needs dual_warm_start)
    equality_start_max_knots: 2000  # equality_start applies where N is at most this
    newton_restart: true            # after an accepted SCP step: the new QP's Newton point is a restart candidate
    lazy_trust_region: true         # leave the trust-region rows out of the QP until a solution leaves the trust region
    coarse_start: true              # a guess with 100 knots or more inside the keep-outs is first solved on a grid ten times coarser (at least 40 knots)
    # discretisation and horizon
    num_knots: 100                  # N, the number of time intervals; 0 = ceil(horizon / time_step_s)
    time_step_s: 0.2                # time step used when num_knots is 0, s
    horizon_rule: auto              # 'auto': horizon_margin x the limit-respecting trapezoid time (min 5 s); 'fixed': horizon_s
    horizon_s: 20.0                 # horizon when horizon_rule is 'fixed', s
    horizon_margin: 1.5             # margin of the 'auto' horizon rule
    # warm start
    initial_guess: auto             # initial guess: auto | cold | nn | nn_set
    model_path: ""                  # warm-start model weights (either architecture); empty = the shipped model of the guess kind
    # how close the trajectory must end to the goal
    goal_tolerance_pos: 0.01        # distance the trajectory may end from the goal, m
    goal_tolerance_att: 0.01        # attitude error the trajectory may end with, rad
    # robot and keep-out margin
    robot_radius: 0.26              # robot radius used against keep-out boxes, m
    clearance: 0.05                 # extra clearance from keep-out boxes beyond the radius, m
    # zones (replaced at run time by what arrives on mob/mapper/zones)
    zones_file: ""                  # zone YAML (keep-in union + keep-outs); empty = the environment's (config/zones/<env>.yaml)
    zone_inflation: 0.3             # robot inflation against the zones, as the choreographer validates (Astrobee: 0.28 + 0.02), m
    # Astrobee Plan-goal fields, pushed by the choreographer before each plan
    faceforward: false              # Astrobee's face-forward flag; the SCP planner plans holonomic 6-DOF motions and only reports it
    desired_vel: 0.2                # speed limit, m/s
    desired_accel: 0.0175           # acceleration limit (force limit = mass x this), m/s^2
    desired_omega: 0.1745           # angular rate limit, rad/s
    desired_alpha: 0.1745           # angular acceleration limit (moment limit = min(J) x this), rad/s^2
    desired_rate: 1.0               # minimum setpoint rate of the returned segment, Hz
    max_time: 10.0                  # time budget of one plan, s (0 = none)
