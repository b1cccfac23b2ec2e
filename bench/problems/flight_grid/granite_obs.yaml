name: granite_obs
environment: granite
start: {position: [-0.65, -0.55, -0.675], orientation: [0, 0, 0, 1]}
goal: {position: [0.6, 0.55, -0.675], orientation: [0, 0, 0.3826834, 0.9238795]}
obstacles:
  - {min: [-0.15, -0.1, -2.0], max: [0.15, 0.2, 0.0]}
time_step_s: 0.05
