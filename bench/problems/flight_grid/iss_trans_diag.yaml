name: iss_trans_diag
environment: iss
start: {position: [10.4, -8.2, 4.3], orientation: [0, 0, 0, 1]}
goal: {position: [11.3, -7.2, 5.2], orientation: [0, 0, 0, 1]}
time_step_s: 0.05
