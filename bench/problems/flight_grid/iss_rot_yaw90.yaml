name: iss_rot_yaw90
environment: iss
start: {position: [10.9, -7.0, 4.8], orientation: [0, 0, 0, 1]}
goal: {position: [11.0, -6.8, 4.8], orientation: [0, 0, 0.7071068, 0.7071068]}
time_step_s: 0.05
