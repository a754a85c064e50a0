# Scene C of the paper (Table 4): BrnoCompSpeed highway session, camera panned left.
name: C
description: Highway, BrnoCompSpeed (paper Table 4, scene C)
camera: {focal: 3384.25, tilt: 0.26295, pan: -0.24869, height: 8.12649, image_size: [1920, 1080]}
region: {along: 60, across: 15}
road:
  carriageways:
    - {lanes: 2, direction: away, offset: -14.0}
    - {lanes: 2, direction: toward, offset: -6.0}
  shoulder: 2.0
traffic: {vehicles: [5, 12], congestion: [0.0, 0.6]}
