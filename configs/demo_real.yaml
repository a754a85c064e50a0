# The CPU config of `make demo-real` (scripts/demo_real.py): scene A's REAL view (scenes/A_real.yaml: the
# official calibration, a plate built from the real stills, detailed vehicles with sky-reflecting glass,
# lamps, number plates and contact shadows), rendered at half size (960x540, `camera.render_scale: 0.5`).
# The network sees rows 81-540 (`crop`: above them only vehicles beyond ~170 m) resized to 640x320 and
# stretched to give the far rows more pixels (`far_stretch`), and runs unchanged on the real 1920x1080 frames
# (the crop is a fraction, the stretch a pixel map of the input, the camera each frame's own).
# Same network and losses as configs/demo.yaml; trained on the synthetic frames (round 0), then fine-tuned
# with the pseudo-labels of the unlabelled real frames mixed in (round 1, scripts/demo_real.py).
seed: 0
data:
  train: [{root: runs/demo-real/data, split: train}]
  val: [{root: runs/demo-real/data, split: val}]
  input_size: [640, 320]
  crop: [0.0, 0.15, 1.0, 1.0]  # (left, top, right, bottom) fractions: rows 81-540 of 540
  # the input's top row 1.3x larger about column 0.35 of its width, the bottom row 1.3x flatter: on the val split the
  # cars within 120 m found at 3D IoU 0.5 79 % -> 85 %, at 100-120 m 50 % -> 69 % (round 0, float32, seed 0; the crop
  # alone 79 %, 53 %); docs/synthetic_to_real.md, "More rows for the far road"
  far_stretch: [1.3, 0.35]
  resize: resize
  max_objects: 64
  workers: 2
model:
  backbone: resnet18
  fpn_channels: 128
  upsample: bilinear
loss:
  weights: {size: 1.0}
  class_weights: [1.0, 8.0, 3.0]  # Car, Truck, Bus
  # a peak of visibility v weighs 1 + 3 (1 - v): on the val split AP3D@0.5 0.450 -> 0.501, cars within 120 m found
  # at 3D IoU 0.5 78 % -> 78 % (round 0, float32, seed 0; docs/synthetic_to_real.md, "Hidden vehicles weighted")
  occlusion_weight: 3.0
augment: {enabled: true, color_jitter: 0.3, hue: 5, flip: 0.0, perspective: 0.0}
schedule:
  epochs: 4  # 3 before: on the val split AP3D@0.5 0.411 -> 0.480 (bfloat16 runs/dr-scale vs runs/dr-e4, docs/synthetic_to_real.md)
  frozen_epochs: 0
  batch_size: 8
  lr: 1.0e-3
  lr_schedule: step
  step_epochs: [3]
  early_stop_patience: 4
  cpu_bf16: false       # float32 on every CPU (the budget's precision); auto / true opt in to bfloat16
# predict_threshold: the operating point `centerloc3d predict` uses by default (0.2, chosen on our three real
# frames with hand-drawn boxes: at 0.3-0.4 it misses real cars that score 0.2-0.3, below 0.1 false positives rise;
# docs/synthetic_to_real.md, "Read again"); score_threshold stays low for AP
# max_distance: the model reports the boxes whose centre stands within 120 m of the camera's foot (the issue's range,
# the paper's D_ry of scene A). On the val split (seed 0, score 0.2) the detections at 120-140 m were 47-54 % of them
# at 3D IoU >= 0.5 with a vehicle (70 % at 100-120 m, 86-91 % at 40-100 m): the cut at 120 m leaves every car within
# 120 m found as before (773 and 792 of 940, round 0 and the demo's model; 118 m loses 7-8) and the detections not
# matched in 3D 2.30-2.36 -> 1.57-1.42 a frame (docs/synthetic_to_real.md, "A reporting range"); pseudo-label and
# calibrate-sizes see every detection; `--max-distance none` for the whole road
eval: {K: 64, score_threshold: 0.05, one_class_per_peak: true, predict_threshold: 0.2, max_distance: 120}
log: {tensorboard: true, images: 2}
