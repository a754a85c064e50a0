# Fine-tuning on real (or mixed) frames from a synthetic pretraining:
#   centerloc3d train --config configs/finetune.yaml --init-from runs/pretrain/best.pt --out runs/finetune
# Mixed sampling: each source is drawn in proportion to its weight. Validation uses frames that are in no
# training source: the real val split (the real training frames are the train split, not trainval, which
# holds val) and nothing synthetic; the test split is left for one final `centerloc3d eval`.
seed: 0
data:
  train:
    - {root: data/svld3d/DATA2021, split: train, weight: 3.0}       # real frames (not val, not test)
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
