# The fast CPU config of `make demo`, chosen on validation data (README, "The demo"): ResNet-18 with a
# 64-channel FPN, bilinear stride-4 fusion into 32 channels and 32-channel heads (the paper's widths are 256 /
# 64 / 64; the narrow neck and heads make a float32 step about a quarter cheaper, which buys more epochs in
# the same time). The demo scenes are rendered at 384x224; the network sees rows 48-224 of them (`crop`: the
# rows above hold no labelled vehicle, the region ends lower) resized to 384x160, 29 % fewer pixels a step than
# the whole frame. float32 on every CPU (`cpu_bf16: false`; `--cpu-bf16 auto` opts in to bfloat16 autocast where the
# CPU runs it natively, a different model), 6 epochs of the 1080 training frames (810 steps at batch 8), lr 1e-3 dropped x0.1
# after 5. The heatmap's truck and bus peaks weigh 8x and 3x a car's (`class_weights`; 4 % and 8 % of the
# vehicles: unweighted, the truck channel never fires), and decoding keeps one class per peak (a truck that
# also scores as a bus is one detection). The dimension loss is weighted 1.0 instead of the paper's 0.1: with
# so few steps the 3D boxes' size is what limits the 3D IoU. Evaluation keeps peaks down to 0.05: AP is
# computed over the ranked detections, a higher threshold only cuts recall.
# Data: synthetic frames of scenes demo_A and demo_pan0 (shaped vehicles) written by scripts/demo.py, the
# training frames with 8-16 vehicles requested per frame (the held-out frames: the scenes' own 4-9).
seed: 0
data:
  train: [{root: runs/demo/data, split: train}]
  val: [{root: runs/demo/data, split: val}]
  input_size: [384, 160]
  crop: [0.0, 0.2143, 1.0, 1.0]  # (left, top, right, bottom) fractions: rows 48-224 of 224
  resize: resize
  max_objects: 64
  workers: 2
model:
  backbone: resnet18
  fpn_channels: 64
  fused_channels: 32
  head_channels: 32
  upsample: bilinear
  # the vertex head regresses offsets from its cell (not the paper's): on the val split AP3D@0.5 0.500 -> 0.527,
  # AP3D@0.7 0.228 -> 0.307, AP2D@0.7 0.325 -> 0.556 (float32, seed 0); docs/synthetic_to_real.md, "The pictures
  # draw the box the detection reports"
  vertex_origin: cell
loss:
  weights: {size: 1.0}
  class_weights: [1.0, 8.0, 3.0]  # Car, Truck, Bus
augment: {enabled: true, color_jitter: 0.2, hue: 3, flip: 0.5, perspective: 0.0}
schedule:
  epochs: 6
  frozen_epochs: 0
  batch_size: 8
  lr: 1.0e-3
  lr_schedule: step
  step_epochs: [5]
  early_stop_patience: 4
  cpu_bf16: false
eval: {K: 64, score_threshold: 0.05, one_class_per_peak: true}
log: {tensorboard: true, images: 2}
