# The paper's schedule (CenterLoc3D section 5.1): Adam lr 1e-3, ReduceLROnPlateau x0.1 after 3 flat epochs,
# backbone frozen for the first 60 epochs at batch 16, then unfrozen at batch 8, 100 epochs in all,
# early stop after 7 flat validation epochs, 9:1 train/val split with a fixed seed. Input 512x512 letterbox.
# Point data.train at your dataset roots (synthetic from simgen and/or the official SVLD-3D tree).
seed: 0
data:
  train:
    - {root: data/svld3d/DATA2021, split: trainval}
  val_fraction: 0.1
  input_size: [512, 512]
  resize: letterbox
  max_objects: 128
  workers: 4
model:
  backbone: resnet50
  num_classes: 3
  fusion_weights: [0.5, 0.2, 0.1, 0.1, 0.1]
  pretrained: null      # path of a torchvision-format ResNet-50 state_dict, if you have one locally
loss:
  weights: {heatmap: 1.0, offset: 1.0, vertex: 0.1, size: 0.1, reprojection: 0.1, ciou: 1.0}
  official: false
augment: {enabled: true, color_jitter: 0.3, hue: 5, flip: 0.5, perspective: 0.3, perspective_strength: 0.04}
schedule:
  epochs: 100
  frozen_epochs: 60
  batch_size_frozen: 16
  batch_size: 8
  lr: 1.0e-3
  plateau_patience: 3
  plateau_factor: 0.1
  early_stop_patience: 7
  cpu_bf16: false       # CPU training in float32 everywhere; auto: bfloat16 autocast where the CPU runs it natively (AVX512-BF16 / AMX)
eval: {K: 100, score_threshold: 0.1}
