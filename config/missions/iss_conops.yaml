# Replay of the ISS test session (13 Feb 2025, paper's CONOPS) at the flight's settings: undock, HOME,
# 18 round trips from HOME in the JEM, each flown cold (the flight's start), warm (the paper's learned
# start, nn) and auto (ours), virtual obstacles per trajectory, GuSTO on the 20 Hz grid (0.05 s) inside
# the choreographer's 10 s plan deadline. iss_conops_coarse.yaml is the same session on a 0.5 s grid.
# ISS world frame, metres, quaternions [qx, qy, qz, qw]. Obstacles for Obs_Seen follow the training
# distribution (sides 0.15-0.5 m, centre within 1 m of the JEM workspace origin 10.93 -6.0 4.85);
# Obs_OOD ones are larger (0.7-0.9 m) or placed far from it.
name: iss_conops
environment: iss
description: ISS JEM test session, 18 trajectories x (cold, warm, auto), flight grid
dock: {position: [9.816, -9.806, 4.293], orientation: [0, 0, 0, 1]}
undock: {position: [10.5, -9.25, 4.5], orientation: [0, 0, 0, 1]}
home: {position: [10.9, -7.5, 4.9], orientation: [0, 0, 0, 1]}
modes: {cold: cold, warm: nn, auto: auto}
real_time_factor: 10
planner: scp
fallback_planner: trapezoidal
defaults:
  time_step_s: 0.05       # the paper's dynamic discretisation parameter: the flight's 20 Hz grid
  max_iterations: 15
  osqp_max_iter: 1000
abort: {on_localization_loss: true, on_tolerance_violation: true}
trajectories:
  - {id: T01, category: TransOnly, waypoints: [{position: [11.5, -6.5, 4.9], orientation: [0, 0, 0, 1]}]}
  - {id: T02, category: TransOnly, waypoints: [{position: [10.4, -6.2, 5.2], orientation: [0, 0, 0, 1]}]}
  - {id: T03, category: TransOnly, waypoints: [{position: [11.2, -8.8, 4.6], orientation: [0, 0, 0, 1]}]}
  - id: T04
    category: TransOnly
    waypoints:
      - {position: [10.6, -7.5, 5.4], orientation: [0, 0, 0, 1]}
      - {position: [11.3, -7.0, 4.6], orientation: [0, 0, 0, 1]}
  - {id: T05, category: TransOnly, waypoints: [{position: [11.0, -5.5, 4.9], orientation: [0, 0, 0, 1]}]}
  - {id: T06, category: Trans+RotOnly, waypoints: [{position: [11.3, -6.8, 4.9], orientation: [0, 0, 0.7071068, 0.7071068]}]}
  - {id: T07, category: Trans+RotOnly, waypoints: [{position: [10.6, -7.0, 5.0], orientation: [0, 0, -0.7071068, 0.7071068]}]}
  - {id: T08, category: Trans+RotOnly, waypoints: [{position: [11.0, -8.2, 4.7], orientation: [0.3826834, 0, 0, 0.9238795]}]}
  - {id: T09, category: Trans+RotOnly, waypoints: [{position: [11.4, -6.5, 5.2], orientation: [0, 0, 1, 0]}]}
  - id: T10
    category: Trans+RotOnly
    waypoints:
      - {position: [10.9, -6.8, 4.9], orientation: [0, 0.5, 0, 0.8660254]}
      - {position: [11.2, -7.2, 5.2], orientation: [0, 0, 0.7071068, 0.7071068]}
  - id: T11
    category: Obs_Seen
    waypoints: [{position: [10.9, -5.6, 4.9], orientation: [0, 0, 0, 1]}]
    obstacles: [{min: [10.75, -6.65, 4.75], max: [11.05, -6.35, 5.05]}]
  - id: T12
    category: Obs_Seen
    waypoints: [{position: [11.4, -5.5, 5.0], orientation: [0, 0, 0.7071068, 0.7071068]}]
    obstacles: [{min: [10.95, -6.525, 4.75], max: [11.35, -6.275, 5.15]}]
  - id: T13
    category: Obs_Seen
    waypoints: [{position: [10.5, -5.8, 4.7], orientation: [0, 0, 0, 1]}]
    obstacles: [{min: [10.525, -6.7, 4.625], max: [10.875, -6.5, 4.975]}]
  - id: T14
    category: Obs_Seen
    waypoints: [{position: [11.0, -5.2, 5.2], orientation: [0.258819, 0, 0, 0.9659258]}]
    obstacles: [{min: [10.725, -6.35, 4.825], max: [11.175, -6.05, 5.275]}]
  - id: T15
    category: Obs_OOD
    waypoints: [{position: [10.9, -5.4, 4.9], orientation: [0, 0, 0, 1]}]
    obstacles: [{min: [10.5, -6.85, 4.5], max: [11.3, -6.05, 5.3]}]
  - id: T16
    category: Obs_OOD
    waypoints: [{position: [11.1, -9.6, 4.8], orientation: [0, 0, 0, 1]}]
    obstacles: [{min: [10.825, -8.775, 4.675], max: [11.175, -8.425, 5.025]}]
  - id: T17
    category: Obs_OOD
    waypoints: [{position: [10.95, -5.6, 4.85], orientation: [0, 0, 0.7071068, 0.7071068]}]
    obstacles: [{min: [10.5, -6.6, 4.4], max: [11.4, -6.4, 5.3]}]
  - id: T18
    category: Obs_OOD
    waypoints: [{position: [11.5, -9.0, 5.2], orientation: [0, 0, 0, 1]}]
    obstacles: [{min: [10.85, -8.65, 4.65], max: [11.55, -7.95, 5.35]}]
