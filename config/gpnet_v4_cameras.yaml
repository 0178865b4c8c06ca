# GPNet v4 with the cameras but without the hand-eye error: config/gpnet_v4.yaml (the same
# network, schedule, seed and camera presets) whose online clouds are not moved by a hand-eye
# error. With the error, v4 was below its pair without the cameras on d435 views (docs/RESULTS.md,
# "The validation set that decides"): a cloud moved while its labels stay is label noise of up
# to 3 mm / 0.5 deg, and after the level-table correction and the calibration no such offset is
# left at run time. This run tells the cameras' part from the error's.
#   CONFIG=config/gpnet_v4_cameras.yaml RUN=runs/gpnet_v4_cameras KEPT=checkpoints/v4/gpnet_v4_cameras \
#   bash scripts/make_model_v4.sh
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
  view_cameras: [ideal, d435, d455, dex]
