name: iss_trans_long
environment: iss
start: {position: [10.9, -8.8, 4.85], orientation: [0, 0, 0, 1]}
goal: {position: [10.9, -6.3, 4.85], orientation: [0, 0, 0, 1]}
time_step_s: 0.05
