# GPNet v2s: the shipped v2 network unchanged (same cost), fine-tuned from v2 on the labels without
# v2's flat cylinders (shape version 3, labels/gpnet_v3_categories; docs/DATASETS.md):
#   CONFIG=config/gpnet_v2s.yaml RUN=runs/gpnet_v2s KEPT=checkpoints/v3/gpnet_v2s \
#   DATA="labels/gpnet_v2:random_urdfs,families labels/gpnet_v3_categories" bash scripts/make_model_v3.sh
# A fine-tune, so half v2's learning rate and 3000 steps (the v3s run's best came at 2500).
# Model selection: simulated success@10% on the validation objects, 2 views each (the test split is
# never read); stops after 8 validations without a better one.
# (defaults: GPNetConfig, TrainConfig; a file names only what it changes)
model: {}
train:
  steps: 3000
  lr: 0.00025
  val_objects: 48
  val_sim: true
  select_on: sim_success@10
  patience: 8
  seed: 5
