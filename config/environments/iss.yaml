# ISS Japanese Experiment Module (JEM), ISS world frame, SI units.
# Robot: Astrobee's world inertia from astrobee/config/worlds/iss.config.
# Keep-in: bounding box of the flight keep-in zones KeepinSet 6 (JPM main) and 7 (aft end, dock).
# Limits: Astrobee "nominal" flight mode (hard_limit_vel 0.2 m/s, accel 0.0175 m/s^2,
# omega 0.1745 rad/s, alpha 0.1745 rad/s^2); force limit = mass * accel, moment limit =
# min(J) * alpha, as the flight planner_scp_gusto derives them.
name: iss
description: ISS JEM (Japanese Experiment Module), 3-D free flight
frame_id: world
planar: false
robot:
  name: astrobee_iss
  mass: 9.583788668
  inertia: [0.153427995, 0.14271405, 0.162302759]
  radius: 0.26
keep_in:
  min: [9.536, -11.637, 3.751]
  max: [12.336, -2.753, 5.951]
flight_mode:
  name: nominal
  desired_vel: 0.2
  desired_accel: 0.0175
  desired_omega: 0.1745
  desired_alpha: 0.1745
# The paper's sampling workspace: a 1.5 m x 6.4 m x 1.7 m volume inside the JEM main module.
sampling:
  workspace:
    min: [10.18, -9.2, 4.0]
    max: [11.68, -2.8, 5.7]
  # obstacles are placed with their centre within `obstacle_offset_max` of this origin
  origin: [10.93, -6.0, 4.85]
  obstacle_offset_max: 1.0
  obstacle_size_min: [0.15, 0.15, 0.15]
  obstacle_size_max: [0.5, 0.5, 0.5]
