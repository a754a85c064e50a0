# Scene D of the paper (Table 4): urban road, long focal, pan slightly left.
name: D
description: Urban road (paper Table 4, scene D)
camera: {focal: 3743.78, tilt: 0.11225, pan: -0.07516, height: 7.35340, image_size: [1080, 720]}
region: {along: 80, across: 10}
road:
  lane_width: 3.25
  carriageways:
    - {lanes: 2, direction: away, offset: -7.5}
    - {lanes: 2, direction: toward, offset: -0.7}
  shoulder: 1.0
  barriers: false
  terrain: urban
traffic: {vehicles: [4, 10], congestion: [0.2, 0.8], mix: {Car: 0.85, Truck: 0.03, Bus: 0.12}}
