# The fast CPU config of `make demo`: ResNet-18, 512x288 input (the 16:9 frames resized, no padding),
# a short schedule. Data: synthetic frames of scenes A and edge_pan0 written by scripts/demo.py.
seed: 0
data:
  train: [{root: runs/demo/data, split: train}]
  val: [{root: runs/demo/data, split: val}]
  input_size: [512, 288]
  resize: resize
  max_objects: 64
  workers: 2
model:
  backbone: resnet18
augment: {enabled: true, color_jitter: 0.2, hue: 3, flip: 0.5, perspective: 0.0}
schedule:
  epochs: 6
  frozen_epochs: 0
  batch_size: 8
  lr: 1.0e-3
  plateau_patience: 2
  early_stop_patience: 4
eval: {K: 64, score_threshold: 0.2}
log: {tensorboard: true, images: 2}
