# NASA Ames granite table: 2 m x 2 m, planar (z, roll and pitch fixed), air-bearing sled.
# Robot: astrobee/config/worlds/granite.config (mass 18.9715 kg, inertia 0.2517 I).
# Keep-in: astrobee/resources/zones/granite.bin, KEEPIN (-1, -1, -2) .. (1, 1, 0).
name: granite
description: NASA Ames granite table, planar 3-DOF
frame_id: world
planar: true
plane_z: -0.675
robot:
  name: astrobee_granite
  mass: 18.9715
  inertia: [0.2517, 0.2517, 0.2517]
  radius: 0.26
keep_in:
  min: [-1.0, -1.0, -2.0]
  max: [1.0, 1.0, 0.0]
flight_mode:
  name: nominal
  desired_vel: 0.2
  desired_accel: 0.0175
  desired_omega: 0.1745
  desired_alpha: 0.1745
sampling:
  workspace:
    min: [-0.74, -0.74, -0.675]
    max: [0.74, 0.74, -0.675]
  origin: [0.0, 0.0, -0.675]
  obstacle_offset_max: 0.5
  obstacle_size_min: [0.1, 0.1, 2.0]
  obstacle_size_max: [0.3, 0.3, 2.0]
