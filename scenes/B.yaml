# Scene B of the paper (Table 4): BrnoCompSpeed highway session.
name: B
description: Highway, BrnoCompSpeed (paper Table 4, scene B)
camera: {focal: 3994.17, tilt: 0.15717, pan: 0.35346, height: 8.07100, image_size: [1920, 1080]}
region: {along: 120, across: 25}
road:
  carriageways:
    - {lanes: 2, direction: toward, offset: 12.0}
    - {lanes: 2, direction: away, offset: 21.5}
  shoulder: 2.5
traffic: {vehicles: [6, 14], congestion: [0.0, 0.5]}
