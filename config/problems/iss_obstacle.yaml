# Obstacle avoidance with a 90 degree yaw: a virtual keep-out box on the straight line.
name: iss_obstacle
environment: iss
start:
  position: [10.9, -8.0, 4.85]
  orientation: [0.0, 0.0, 0.0, 1.0]
goal:
  position: [10.9, -6.0, 4.85]
  orientation: [0.0, 0.0, 0.7071068, 0.7071068]
obstacles:
  - {min: [10.7, -7.2, 4.6], max: [11.1, -6.8, 5.1]}
num_knots: 50
robot:
  radius: 0.26
  clearance: 0.05
