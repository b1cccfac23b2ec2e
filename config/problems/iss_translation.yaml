# A TransOnly move in the JEM (ISS world frame): 1.5 m along the module, attitude unchanged.
name: iss_translation
environment: iss
start:
  position: [10.9, -8.0, 4.8]
  orientation: [0.0, 0.0, 0.0, 1.0]
goal:
  position: [11.2, -6.6, 5.0]
  orientation: [0.0, 0.0, 0.0, 1.0]
num_knots: 50
