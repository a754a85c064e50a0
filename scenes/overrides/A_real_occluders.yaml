# The plate's static things in front of scene A_real's far lanes (`background.occluders`, see README "Synthetic
# traffic over real views"), as sections to merge into scenes/A_real.yaml:
#   scripts/demo_real.py --scene-override scenes/overrides/A_real_occluders.yaml
# (tried, not adopted by the demo: docs/synthetic_to_real.md, "What stands in front of the far lanes").
background:
  # What of the plate stands in front of the far carriageway's lanes, measured on the plate with the scene's (official) calibration
  # (feet back-projected to z = 0; heights on the plane of the foot; a box's width matched to its width in pixels).
  # In every real frame the central guard rail hides the lower side of the cars in the far left lane (a ray from the
  # camera to z = 0 at x = 17.1 m passes the rail 0.2 m up) and the poles and sign boards hide strips of the cars
  # behind them; without these a synthetic car was drawn over all of it (e.g. BrnoCompSpeed's screen: a silver car
  # at 35 m behind the rail and the first pole). The near carriageway's cars stand in front of all of them.
  occluders:
    # the beam's top and lower edge at 29-42 m lie at z 0.75 and 0.44 m on the plane x = 16.9 m (a W-beam rail)
    - {name: central guard rail (beam), center: [16.9, 135.0], dims: [230.0, 0.1, 0.31], bottom: 0.44}
    - {name: sign pole (Olympia), center: [16.0, 31.1], dims: [0.15, 0.15, 12.0]}
    - {name: lamp post with signs, center: [15.72, 71.75], dims: [0.2, 0.2, 12.0]}
    - {name: its upper sign boards, center: [16.1, 71.75], dims: [0.05, 2.0, 1.4], bottom: 3.4}
    - {name: its lower sign board (Kralovo Pole), center: [16.05, 71.75], dims: [0.05, 0.9, 1.2], bottom: 2.2}
    - {name: gantry leg, center: [15.22, 86.2], dims: [0.3, 0.3, 5.6]}
    - {name: lamp post, center: [15.47, 110.2], dims: [0.2, 0.2, 12.0]}
