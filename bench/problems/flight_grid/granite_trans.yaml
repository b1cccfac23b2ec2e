name: granite_trans
environment: granite
start: {position: [-0.6, -0.4, -0.675], orientation: [0, 0, 0, 1]}
goal: {position: [0.55, 0.45, -0.675], orientation: [0, 0, 0, 1]}
time_step_s: 0.05
