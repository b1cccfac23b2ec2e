# An unseen ISS problem with one training-size box across the middle of the straight line (issue 19's check set), default N = 100.
name: unseen_box_12
environment: iss
start:
  position: [10.6270705, -4.6838301, 4.4480931]
  orientation: [-0.2186843, -0.4616346, 0.5302161, 0.6767138]
goal:
  position: [11.4299441, -5.6281395, 5.3838381]
  orientation: [0.3694372, -0.8533804, -0.2996879, 0.2131787]
obstacles:
- min: [10.9334156, -5.2237436, 4.8174325]
  max: [11.164449, -4.9886266, 5.0729417]
