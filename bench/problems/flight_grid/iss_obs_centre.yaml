name: iss_obs_centre
environment: iss
start: {position: [10.9, -8.2, 4.85], orientation: [0, 0, 0, 1]}
goal: {position: [10.9, -5.9, 4.85], orientation: [0, 0, 0, 1]}
obstacles:
  - {min: [10.7, -7.25, 4.65], max: [11.1, -6.85, 5.05]}
time_step_s: 0.05
