# The demo's first scene: scene A's view (paper Table 4) rendered at 384x224 (the demo network sees rows 48-224, resized to 384x160)
# (the focal scales with the width, 2878.13 x 384 / 1920; 224 rows instead of 216 show 4 more rows at the top
# and bottom), traffic in the nearest 60 m of the region so that a model trained for a few minutes on a CPU
# can localise it. Used by `make demo` (scripts/demo.py).
name: demo_A
description: Scene A's view at 384x224, region shortened to 60 m (demo)
camera: {focal: 575.626, tilt: 0.17874, pan: 0.26604, height: 10.11908, image_size: [384, 224]}
region: {along: 60, across: 25}
road:
  lane_width: 3.5
  carriageways:
    - {lanes: 2, direction: toward, offset: 0.5}
    - {lanes: 2, direction: away, offset: 10.0}
  shoulder: 2.5
traffic: {vehicles: [4, 9], congestion: [0.0, 0.5], style: shaped}
