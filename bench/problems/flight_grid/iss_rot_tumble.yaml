name: iss_rot_tumble
environment: iss
start: {position: [10.9, -7.0, 4.8], orientation: [0, 0, 0, 1]}
goal: {position: [11.1, -6.7, 4.9], orientation: [0.5, 0.5, 0.5, 0.5]}
time_step_s: 0.05
