# choreographer_sim parameters (ROS 2 params-file format), loaded by `choreographer_sim` before
# any --params-file you pass. Node names: choreographer, simulator, planner_trapezoidal
# (the planner_scp node reads config/planner_scp.yaml). Defaults follow Astrobee's
# choreographer.config and iss.config; see choreographer_sim/motion.py for every parameter.
choreographer:
  ros__parameters:
    planner: scp                  # registered planner: scp | trapezoidal
    environment: iss
    flight_mode: nominal
    zones_file: ""                # empty: the environment's zone file (config/zones/iss.yaml: Astrobee's keep-in union + JEM keep-outs)
    enable_validation: true
    enable_faceforward: true      # false halves the acceleration limits sent to the planner
    enable_replanning: false      # on a tracking violation or a hazard: halt and replan
    enable_collision_checking: true   # react to mob/mapper/hazard (geometry_msgs/PointStamped) while flying
    hazard_size: 0.1              # side of the keep-out cube a hazard becomes, m
    max_replanning_attempts: 10
    replanning_wait: 1.0
    desired_vel: -1.0             # < 0: the flight mode's hard limit
    desired_accel: -1.0
    desired_omega: -1.0
    desired_alpha: -1.0
    desired_rate: 1.0
    tolerance_pos: 0.05           # already-there tolerances
    tolerance_att: 0.0872
    tolerance_max_time: 3.0
    timeout_plan_connected: 10.0
    timeout_plan_deadline: 10.0
    timeout_plan_response: 10.0
    robot_radius: 0.30            # validation inflation: Astrobee's mapper robot_radius 0.28 + collision_distance 0.02
    validation_rate: 10.0
    pose_timeout: 1.0
    # dynamic planner parameters pushed before each plan; -1 / "" leaves the planner's own value
    plan_max_iterations: -1
    plan_osqp_max_iter: -1
    plan_osqp_eps_abs: -1.0
    plan_osqp_eps_rel: -1.0
    plan_convergence_tolerance: -1.0
    plan_num_knots: -1
    plan_time_step_s: -1.0
    plan_initial_guess: ""        # cold | nn | nn_set | auto
    plan_model_path: ""           # warm-start model prefix (either architecture)

simulator:
  ros__parameters:
    environment: iss
    initial_position: [10.9, -7.0, 4.9]
    initial_orientation: [0.0, 0.0, 0.0, 1.0]
    rate_hz: 62.5                 # Astrobee's GNC rate
    real_time_factor: 1.0         # sim seconds per wall second
    telemetry_rate_hz: 62.5
    force_noise_std: 0.0
    torque_noise_std: 0.0
    drift_rate: 0.0
    position_noise: 0.0
    attitude_noise: 0.0
    lost_drift_rate: 0.01
    seed: 0
    publish_clock: true
    clock_rate_hz: 10.0           # /clock rate, Hz of sim time (every message reaches the bag)

planner_trapezoidal:
  ros__parameters:
    epsilon: 1.0e-3
    faceforward_shim: 0.2
