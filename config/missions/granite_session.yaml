# A ground-test session on the NASA Ames granite table (planar): HOME at the table centre.
name: granite_session
environment: granite
description: granite table session, 6 trajectories x (cold, warm)
dock: {position: [-0.4, 0.4, -0.675], orientation: [0, 0, 0, 1]}
home: {position: [0.0, 0.0, -0.675], orientation: [0, 0, 0, 1]}
modes: {cold: cold, warm: nn}
defaults: {time_step_s: 0.5, max_iterations: 15}
trajectories:
  - {id: G1, category: TransOnly, waypoints: [{position: [0.6, 0.5, -0.675], orientation: [0, 0, 0, 1]}]}
  - {id: G2, category: TransOnly, waypoints: [{position: [-0.6, -0.4, -0.675], orientation: [0, 0, 0, 1]}]}
  - {id: G3, category: Trans+RotOnly, waypoints: [{position: [0.5, -0.5, -0.675], orientation: [0, 0, 0.7071068, 0.7071068]}]}
  - {id: G4, category: Trans+RotOnly, waypoints: [{position: [-0.5, 0.5, -0.675], orientation: [0, 0, 1, 0]}]}
  - id: G5
    category: Obs_Seen
    waypoints: [{position: [0.7, 0.7, -0.675], orientation: [0, 0, 0, 1]}]
    obstacles: [{min: [0.3, 0.3, -2.0], max: [0.4, 0.4, 0.0]}]
  - id: G6
    category: Obs_OOD
    waypoints: [{position: [-0.7, -0.7, -0.675], orientation: [0, 0, 0.7071068, 0.7071068]}]
    obstacles: [{min: [-0.52, -0.4, -2.0], max: [-0.18, -0.3, 0.0]}]  # 0.34 m side: longer than any in training
