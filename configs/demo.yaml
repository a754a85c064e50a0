# The fast CPU config of `make demo`: ResNet-18 with a 128-channel FPN, 512x288 input (the 16:9 frames
# resized, no padding), bfloat16 autocast on the CPU (schedule.cpu_bf16: a training step is about 2.5x
# faster than in float32 on CPUs with AVX512-BF16 / AMX, `make bench-train`), 6 epochs of the 1440
# training frames with lr 1e-3 dropped x0.1 after 4 epochs (about 21 minutes on a 2-core CPU).
# Measured worse here (full demo runs, see the README): a constant rate, a warm-up + cosine decay over
# the run. The dimension loss is weighted 1.0 instead of the paper's 0.1: with so few steps the 3D boxes'
# size is what limits the 3D IoU. Evaluation keeps peaks down to 0.05: AP is computed over the ranked
# detections, a higher threshold only cuts recall.
# Data: synthetic frames of scenes demo_A and demo_pan0 written by scripts/demo.py.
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
  fpn_channels: 128
loss:
  weights: {size: 1.0}
augment: {enabled: true, color_jitter: 0.2, hue: 3, flip: 0.5, perspective: 0.0}
schedule:
  epochs: 6
  frozen_epochs: 0
  batch_size: 8
  lr: 1.0e-3
  lr_schedule: step
  step_epochs: [4]
  early_stop_patience: 4
  cpu_bf16: true
eval: {K: 64, score_threshold: 0.05}
log: {tensorboard: true, images: 2}
