# Fine-tune the shipped model on your own objects beside the committed label set (docs/DATASETS.md):
#   gpnet data labels --files my_parts/ --work data/mine --out labels/mine
#   gpnet train --data labels/gpnet_v2 labels/mine --init models/gpnet.pt --config config/finetune_own.yaml --out runs/mine
# Validation objects come from both sets, half each; best.pt is the best of them on success@10.
# (defaults: GPNetConfig, TrainConfig; a file names only what it changes)
model: {}
train:
  steps: 600
  lr: 0.0002
  warmup_steps: 50
  checkpoint_every: 100
  val_every: 200
  val_objects: 16
