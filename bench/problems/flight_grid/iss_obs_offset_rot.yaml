name: iss_obs_offset_rot
environment: iss
start: {position: [10.7, -8.0, 4.7], orientation: [0, 0, 0, 1]}
goal: {position: [11.2, -6.0, 5.0], orientation: [0, 0, 0.7071068, 0.7071068]}
obstacles:
  - {min: [10.85, -7.2, 4.75], max: [11.2, -6.85, 5.1]}
time_step_s: 0.05
