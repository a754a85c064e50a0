# Calibration edge case: steep tilt (0.9 rad, a camera on a gantry looking almost down).
name: edge_steep_tilt
description: Edge case - steep tilt over the road
camera: {focal: 1400.0, tilt: 0.9, pan: 0.05, height: 9.0, image_size: [1920, 1080]}
region: {along: 14, across: 15}
road:
  carriageways:
    - {lanes: 2, direction: toward, offset: -7.0}
    - {lanes: 2, direction: away, offset: 0.5}
traffic: {vehicles: [3, 8]}
