# Fine-tuning on real (or mixed) frames from a synthetic pretraining:
#   centerloc3d train --config configs/finetune.yaml --init-from runs/pretrain/best.pt --out runs/finetune
# Mixed sampling: each source is drawn in proportion to its weight.
seed: 0
data:
  train:
    - {root: data/svld3d/DATA2021, split: trainval, weight: 3.0}    # real frames
    - {root: data/synthetic, split: train, weight: 1.0}              # keep some synthetic frames
  val:
    - {root: data/svld3d/DATA2021, split: val}
  input_size: [512, 512]
  workers: 4
model: {backbone: resnet50}
augment: {enabled: true}
schedule:
  epochs: 30
  frozen_epochs: 0
  batch_size: 8
  lr: 1.0e-4
  plateau_patience: 3
  early_stop_patience: 7
