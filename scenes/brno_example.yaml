# Synthetic vehicles over a real view: BrnoCompSpeed session0_left (the reference files in ../shared).
# The camera comes from the session's BrnoCompSpeed calibration (world +y toward vp1, the road
# direction), the background from a still of the view, and the road mask keeps vehicles on the
# near carriageway. Paths are relative to this file (scenes/ -> ../../shared = /work/shared).
# Lanes fitted on screen.png: lane markings back-projected to the road plane lie at
# x = 6.95 (left edge line), 10.5, 14.05 (dashed) and 17.6 m (right edge line); the traffic of
# this carriageway comes from vp1 toward the camera. The mask covers y of about 15 to 66 m.
name: brno_example
description: BrnoCompSpeed session0_left, synthetic traffic over the real view (plate + road mask)
camera:
  calib_file: ../../shared/reference/brnocompspeed/session0_left/system_dubska_optimal_calib.json
  image_size: [1920, 1080]
background:
  plate: ../../shared/reference/brnocompspeed/session0_left/screen.png
  road_mask: ../../shared/reference/brnocompspeed/session0_left/video_mask.png
region: {along: 55, across: 12, start: 14}
road:
  lane_width: 3.55
  carriageways:
    - {lanes: 3, direction: toward, offset: 6.95}
  shoulder: 1.0
traffic: {vehicles: [4, 10], congestion: [0.0, 0.6], style: shaped, lateral_std: 0.15}
# overcast day: soft light, the plate already carries the real camera's noise
appearance: {sun_elevation: [30, 70], sun_intensity: [0.8, 1.8], ambient: [0.5, 0.7],
             noise_std: [0, 1.5], blur: [0, 0.4], exposure: [0.95, 1.05], jpeg_quality: [88, 95]}
