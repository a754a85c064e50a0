# Calibration edge case: low mount (2.5 m, a pole at the roadside), shallow view.
name: edge_low_mount
description: Edge case - low camera mount
camera: {focal: 2000.0, tilt: 0.06, pan: 0.1, height: 2.5, image_size: [1920, 1080]}
region: {along: 60, across: 12}
road:
  carriageways:
    - {lanes: 2, direction: toward, offset: 1.0}
    - {lanes: 1, direction: away, offset: 8.5}
  barriers: false
traffic: {vehicles: [3, 8]}
