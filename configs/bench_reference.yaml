# The reference network of the demo's CPU budget (not a training recipe): the demo network of issue 7,
# ResNet-18 / FPN-128 with deconvolution fusion at 512x288, batch 8. Its float32 training step took 3.53 s
# on the slower 2-core CPU the demo budget was set on (25 minutes there); `make bench-train` times it
# beside the demo's own step, in the same process, and prints the budget scaled to this machine:
# 25 min x (this step here / 3.53 s).
seed: 0
data:
  train: [{root: runs/demo/data, split: train}]
  input_size: [512, 288]
  resize: resize
  max_objects: 64
  workers: 0
model:
  backbone: resnet18
  fpn_channels: 128
loss:
  weights: {size: 1.0}
augment: {enabled: false}
schedule: {epochs: 1, frozen_epochs: 0, batch_size: 8, lr: 1.0e-3, cpu_bf16: false}
log: {tensorboard: false}
