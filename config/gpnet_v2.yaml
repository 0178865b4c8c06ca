# GPNet on dataset v2 (scripts/make_dataset_v2.sh: random_urdfs 000-299, 8 shape families, the
# paper's 8 categories; ~1580 training objects), fine-tuned from the v1 model (same model config):
#   gpnet train --data data/gpnet_v2/random_urdfs data/gpnet_v2/families data/gpnet_v2/categories \
#     --config config/gpnet_v2.yaml --init models/gpnet.pt --out runs/gpnet_v2 --resume
# Model selection: simulated success@10% on 48 validation objects (16 per shard), 2 views each;
# the test splits are never read. Stops after 4 validations without a better one.
model:
  num_points: 1024
  neighbours: 48
  neighbour_stride: 5
  direction_bins: 12
  naive: false
  proposals:
    grid_num: 10
    grid_size: 0.22
    pair_max_distance: 0.075
train:
  steps: 8000
  batch_size: 4
  lr: 0.0005
  weight_decay: 0.0001
  alpha: 1.0
  beta: 1.0
  num_contacts: 128
  num_ap: 600
  checkpoint_every: 250
  val_every: 500
  val_objects: 48
  val_views: 2
  val_sim: true
  select_on: sim_success@10
  patience: 4
  seed: 2
