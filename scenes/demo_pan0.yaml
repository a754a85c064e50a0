# The demo's second scene: the pan-0 edge case (scene A with pan exactly 0) at the demo network's input size,
# 384x224, region shortened to 60 m. Used by `make demo` (scripts/demo.py).
name: demo_pan0
description: Edge case pan 0 at 384x224, region shortened to 60 m (demo)
camera: {focal: 575.626, tilt: 0.17874, pan: 0.0, height: 10.11908, image_size: [384, 224]}
region: {along: 60, across: 25}
road:
  lane_width: 3.5
  carriageways:
    - {lanes: 2, direction: toward, offset: -8.0}
    - {lanes: 2, direction: away, offset: 1.0}
  shoulder: 2.5
traffic: {vehicles: [4, 9], congestion: [0.0, 0.5], style: shaped}
