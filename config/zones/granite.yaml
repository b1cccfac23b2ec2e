# Granite table zones (astrobee/resources/zones/granite.bin): one keep-in box.
keepin:
  - {name: granite, min: [-1.0, -1.0, -2.0], max: [1.0, 1.0, 0.0]}
