# Calibration edge case: near-zero pan.
name: edge_pan_small
description: Edge case - scene A with pan 0.0005 rad (|pan| < 1e-3)
camera: {focal: 2878.13, tilt: 0.17874, pan: 0.0005, height: 10.11908, image_size: [1920, 1080]}
region: {along: 120, across: 25}
road:
  lane_width: 3.5
  carriageways:
    - {lanes: 2, direction: toward, offset: -8.0}
    - {lanes: 2, direction: away, offset: 1.0}
  shoulder: 2.5
traffic: {vehicles: [6, 14], congestion: [0.0, 0.5]}
