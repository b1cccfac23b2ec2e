# The short session with an injected localization loss on S1 (warm, leg 0) and a hazard on S2 (warm, leg 1):
# abort, fallback, continue.
name: short_fault
environment: iss
dock: {position: [9.816, -9.806, 4.293], orientation: [0, 0, 0, 1]}   # Astrobee's JPM berth 1
undock: {position: [10.5, -9.25, 4.5], orientation: [0, 0, 0, 1]}     # the undock: exempt from zone validation
home: {position: [10.9, -7.5, 4.9], orientation: [0, 0, 0, 1]}
modes: {cold: cold, warm: nn}
defaults: {time_step_s: 1.0, max_iterations: 12}
trajectories:
  - {id: S1, category: Trans+RotOnly, waypoints: [{position: [11.1, -7.0, 4.9], orientation: [0, 0, 0.3826834, 0.9238795]}]}
  - id: S2
    category: Obs_Seen
    waypoints: [{position: [10.9, -6.6, 4.9], orientation: [0, 0, 0, 1]}]
    obstacles: [{min: [10.8, -7.1, 4.8], max: [11.0, -7.0, 5.0]}]
faults:
  - {trajectory: S1, mode: warm, leg: 0, type: localization_loss, at_s: 5.0}
  - {trajectory: S2, mode: warm, leg: 1, type: hazard, at_s: 2.0}   # mob/mapper/hazard mid-flight: OBSTACLE_DETECTED
