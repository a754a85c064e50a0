# Scene A of the paper (Table 4): BrnoCompSpeed session0_center, highway.
name: A
description: Highway, BrnoCompSpeed session0_center (paper Table 4, scene A)
camera: {focal: 2878.13, tilt: 0.17874, pan: 0.26604, height: 10.11908, image_size: [1920, 1080]}
region: {along: 120, across: 25}
road:
  lane_width: 3.5
  carriageways:
    - {lanes: 2, direction: toward, offset: 0.5}
    - {lanes: 2, direction: away, offset: 10.0}
  shoulder: 2.5
traffic: {vehicles: [6, 14], congestion: [0.0, 0.5]}
