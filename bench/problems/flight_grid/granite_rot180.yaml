name: granite_rot180
environment: granite
start: {position: [-0.3, 0.3, -0.675], orientation: [0, 0, 0, 1]}
goal: {position: [0.2, -0.1, -0.675], orientation: [0, 0, 1, 0]}
time_step_s: 0.05
