name: iss_two_obstacles
environment: iss
start: {position: [10.8, -9.0, 4.8], orientation: [0, 0, 0, 1]}
goal: {position: [11.0, -5.0, 4.9], orientation: [0, 0, 0.3826834, 0.9238795]}
obstacles:
  - {min: [10.7, -8.0, 4.6], max: [11.1, -7.6, 5.0]}
  - {min: [10.75, -6.5, 4.7], max: [11.2, -6.1, 5.1]}
time_step_s: 0.05
