# Scene A of the paper over its REAL view: BrnoCompSpeed session0_center = SVLD-3D session0_center.
# Camera: the official SVLD-3D calibration (f 2878.13 px, tilt 0.17874, pan 0.26604 rad, h 10.119 m).
# Paths are relative to this file (scenes/ -> ../../shared = the shared reference beside the repository).
#
# Plate (not in the repository: built once from the real stills, ~6 s CPU):
#   centerloc3d brno plate --images <the four stills of plate_command below> --out runs/plates/A_real_plate.png
# Per pixel, the largest set of agreeing frames (every channel within 24 grey levels, after registering the
# stills to session0_center_000000 by phase correlation: shifts (0.00, -0.73), (0.00, -0.70), (-0.25, -1.13) px,
# and matching exposure: gains 0.96, 0.95, 1.02) wins, each frame first leaving out its own vehicle blobs;
# where no majority agrees, the frame closest to the smoothed surrounding plate decides. Moving vehicles are
# removed; the PARKED vehicles are KEPT (the red car on the left side strip, and the cars of the car park on the
# right at x ~ 40 m): they are real and static in every frame, outside every lane, so a synthetic vehicle is never
# placed on them; inpainting them from 4 frames that all show them would only paint a smear (the kind of unreal
# texture the detector took for vehicles in issue 12). The official SVLD-3D labels of this camera LABEL the parked
# red car (in each of the 5 frames of ../shared/reference/svld3d/DATA2021_val_excerpt.txt) and not the car park, so
# the red car is `background.parked`: labelled in every synthetic frame (the plate shows it; synthetic vehicles
# hide it or are hidden by it through the depth pass), else a model learns it as background and misses a car that
# real labels count. Its box: our own hand box (scenes/labels/A_real_frames_2d.yaml, 142-222 x 330-398 px)
# lifted with `centerloc3d data lift` (a car of the mean size standing on the road: x 0.06 m, y 82.76 m; the
# lift's rms 3.7 px).
#
# Lanes, fitted to the real markings of the plate: the plate was back-projected to the road plane (z = 0) with
# this calibration, and each line's x was measured as the brightest column (white top-hat, contrast 44-69 grey
# levels) in 5 m slices from y = 20 to 120 m, then fitted x = a + b (y - 60):
#   near carriageway (traffic toward the camera): solid edge 3.205 m, dashed 6.724, dashed 10.278, solid 13.625
#     (b = -0.2 to -1.3 cm/m: the lines fan out slightly against the calibration's road direction, <= 0.8 m over
#     y 20-120 m); least squares x = offset + k w, k = 0..3: offset 3.24 m, w 3.48 m, residuals <= 0.08 m.
#   far carriageway (away): THREE lanes: dashed divider 19.32 m, divider 22.34, right line 25.09 (the right lane
#     becomes an exit beyond y ~ 60 m, hence b up to +-1.9 cm/m), and a left lane between the central reservation's
#     guard rail and the 19.32 m line (its edge line is not bright enough to measure; the rail's top back-projects
#     to x ~ 18 m, its foot ~ 16.7 m). Least squares x = offset + k w, k = 1..3 on the three lines: offset 16.57 m,
#     w 2.83 m (this carriageway's own `lane_width`), residuals <= 0.1 m; lane centres 17.98, 20.81, 23.64 m.
#     The real cars agree: the 7 official far-side labels of DATA2021_val_excerpt.txt stand at x 18.1-18.8 (3) and
#     20.4-20.7 (4), our lifted hand boxes at 18.0-18.5 (3), 20.9-21.4 (3) and 24.4 (1, the exit). (Until
#     2026-12-24 the scene took the 19.32 m line for the left edge and drew two 3.48 m lanes centred at 20.49 and
#     23.97 m: no synthetic car ever drove where 6 of those 14 real ones do; docs/synthetic_to_real.md, "The far
#     carriageway's third lane".)
#   The far lanes measure 2.8-3.0 m under this calibration against 3.48 m near: the calibration shrinks the far
#   side of the road by ~15 %, and real vehicles there look smaller than their true size says. Our hand boxes of
#   the real frames agree: fitting each car's rectangle with `data lift`'s box scaled by s
#   (`scripts/apparent_size.py`) gives a median s of 0.90 on the near carriageway (16 cars) and 0.80 on the far
#   one (6 cars), 0.89 of the near ones; the official labels of the far side (DATA2021_val_excerpt.txt) are 0.78
#   of the prior's mean length. Part of the near 0.90 is the lift's own shrink (a box fitted to the silhouette of a
#   generated car is 0.89-0.98 of its tight box, scripts/lift_bias.py). The carriageways draw their vehicles at
#   size_scale 0.9 (near) and 0.8 (far), the measured medians: chosen on our three real frames (docs/synthetic_to_real.md,
#   "Smaller cars in the view"; two seeds each against 0.85 on the far side only: 12 and 12 of 16 real cars within
#   120 m at 3D IoU >= 0.5 against the lifted hand boxes, against 8 and 9, and the official car matched in both).
# Road mask: BrnoCompSpeed's video_mask (real_frames_sceneA/brno_session0_center_video_mask.png) is its speed
# measurement zone: the near carriageway only, up to y ~ 80 m. It would drop every far-carriageway vehicle and a
# third of the 120 m region, so it is NOT used; vehicles stay on the fitted lanes.
# Traffic of the real frames: 7-15 vehicles in view, mostly cars, free flow; overcast day (no sun shadows),
# slightly soft JPEG frames.
name: A_real
description: Highway, BrnoCompSpeed session0_center real view (paper scene A), synthetic traffic over a plate
camera:
  calib_file: ../../shared/reference/svld3d/Calib/session0_centre_calibParams.xml
  image_size: [1920, 1080]
background:
  plate: ../runs/plates/A_real_plate.png
  plate_command: >-
    centerloc3d brno plate --images ../shared/reference/svld3d/JPEGImages/session0_center_000000.jpg
    ../shared/reference/real_frames_sceneA/session0_center_005213.jpg
    ../shared/reference/real_frames_sceneA/session0_center_005826.jpg
    ../shared/reference/real_frames_sceneA/brno_session0_center_screen.png
    --out runs/plates/A_real_plate.png
  parked:
    - {type: Car, center: [0.06, 82.76], dims: [4.39, 1.79, 1.47]}
  # The central guard rail, poles and sign boards that stand in front of the far lanes, measured on the plate, are
  # NOT listed here (`occluders`): scenes/overrides/A_real_occluders.yaml holds them, for
  # `scripts/demo_real.py --scene-override scenes/overrides/A_real_occluders.yaml`. Trained with them (two seeds) the
  # models found the far side's real cars as often in 2D but placed them worse in 3D (docs/synthetic_to_real.md,
  # "What stands in front of the far lanes"), so the demo's scene leaves them out.
region: {along: 120, across: 25}
road:
  lane_width: 3.48
  carriageways:
    - {lanes: 3, direction: toward, offset: 3.24, size_scale: 0.9}
    - {lanes: 3, direction: away, offset: 16.57, lane_width: 2.83, size_scale: 0.8}
  shoulder: 1.0
# size_jitter: each vehicle's size times U(0.85, 1.15), so that a car's size in the image does not tell where it stands
# (without it a model trained here placed cars drawn 0.9x smaller 0.37 m too near, 1.1x larger 0.24 m too far:
# scripts/size_position_bias.py; on our three real frames its cars sat a median 0.5-0.6 m too near); chosen on those
# three frames, bfloat16 round 0, two training seeds each (docs/synthetic_to_real.md, "Where a car stands, read off its size")
traffic: {vehicles: [6, 16], congestion: [0.0, 0.4], style: detailed, lateral_std: 0.15, size_jitter: 0.15}
# overcast: light mostly from the sky (roofs, bonnets and windscreens brighter than the sides), a soft dark
# contact shadow under every vehicle, no sun shadows; the plate already carries the real camera's noise
appearance: {sun_elevation: [40, 80], sun_intensity: [0.5, 1.2], ambient: [0.35, 0.5], sky_light: [0.3, 0.5],
             contact_shadow: [0.6, 0.85], shadows: false,
             noise_std: [0, 1.5], blur: [0.3, 0.9], exposure: [0.95, 1.05], jpeg_quality: [80, 95]}
