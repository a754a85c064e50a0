# Scene E of the paper (Table 4): urban crossing, wide angle, steep.
name: E
description: Urban road, wide angle (paper Table 4, scene E)
camera: {focal: 1142.26, tilt: 0.33372, pan: 0.14387, height: 7.16644, image_size: [1080, 720]}
region: {along: 60, across: 10}
road:
  lane_width: 3.25
  carriageways:
    - {lanes: 2, direction: toward, offset: -1.0}
    - {lanes: 2, direction: away, offset: 5.8}
  shoulder: 1.0
  barriers: false
  terrain: urban
traffic: {vehicles: [4, 10], congestion: [0.2, 0.8], mix: {Car: 0.85, Truck: 0.03, Bus: 0.12}}
