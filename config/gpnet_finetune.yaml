# The fine-tune behind the v1 models/gpnet.pt: config/gpnet.yaml with lr 5e-4 and seed 1, run as
#   gpnet train --data data/gpnet_v1 --config config/gpnet_finetune.yaml --out runs/gpnet_v3 --init <previous gpnet.pt> --threads 1
# (defaults: GPNetConfig, ProposalConfig, TrainConfig; a file names only what it changes)
model: {}
train:
  lr: 0.0005
  val_objects: 40           # dataset v1 had no val split: its 40 test objects (superseded by v2)
  seed: 1
