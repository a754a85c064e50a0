# Calibration edge case: wide-angle lens (horizontal field of view about 110 deg).
name: edge_wide_angle
description: Edge case - wide-angle camera
camera: {focal: 670.0, tilt: 0.3, pan: 0.2, height: 8.0, image_size: [1920, 1080]}
region: {along: 50, across: 20}
road:
  carriageways:
    - {lanes: 2, direction: toward, offset: -4.0}
    - {lanes: 2, direction: away, offset: 4.0}
traffic: {vehicles: [5, 12]}
