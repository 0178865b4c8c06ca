# GPNet v4 without the cameras: config/gpnet_v4.yaml (the same network, schedule and seed) with
# the online views every earlier model trained on (the cell camera, 1 mm i.i.d. depth noise, no
# hand-eye error): what training with the cameras buys.
#   CONFIG=config/gpnet_v4_ideal.yaml RUN=runs/gpnet_v4_ideal bash scripts/make_model_v4.sh
# The candidate is the last step (last.pt): the validation inside the run (48 objects x 2
# views) draws the curves only; models are compared on the validation set that decides
# (scripts/eval_val8.sh: 180 validation objects x 8 views, paired intervals).
# (defaults: GPNetConfig, TrainConfig; a file names only what it changes)
model:
  num_points: 512
  contacts: 64
  neighbours: 32
  neighbour_stride: 4
  backbone:
    npoints: [128, 32, 8, 2]
train:
  steps: 6000
  lr: 0.0005
  val_objects: 48
  val_sim: true
  val_every: 1500
  select_on: sim_success@10
  seed: 4
  threads: 1
