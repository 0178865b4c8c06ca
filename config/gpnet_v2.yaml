# GPNet on dataset v2 (scripts/make_dataset_v2.sh: random_urdfs 000-299, 8 shape families, the
# paper's 8 categories; ~1580 training objects), fine-tuned from the v1 model (same model config):
#   gpnet train --data data/gpnet_v2/random_urdfs data/gpnet_v2/families data/gpnet_v2/categories \
#     --config config/gpnet_v2.yaml --init models/gpnet.pt --out runs/gpnet_v2 --resume
# Model selection: simulated success@10% on 48 validation objects (16 per shard), 2 views each;
# the test splits are never read. Stops after 8 validations without a better one (on 96 views
# the metric's binomial standard error is about 0.04: 4 validations are too few to judge).
# (defaults: GPNetConfig, ProposalConfig, TrainConfig; a file names only what it changes)
model: {}
train:
  steps: 8000
  lr: 0.0005
  val_objects: 48
  val_sim: true
  select_on: sim_success@10
  patience: 8
  seed: 2
