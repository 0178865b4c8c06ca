# GPNet v4 with the cameras a calibrated cell gives: config/gpnet_v4.yaml (the same network,
# schedule and seed) whose online views draw `ideal`, `d435+calibrated` and `d455+calibrated`
# (docs/CAMERAS.md: every artefact of the D4xx presets but their fixed depth-scale bias, which
# `gpnet calibrate` measures and removes) and no hand-eye error. The runs with the presets as
# they are (config/gpnet_v4_cameras.yaml, and config/gpnet_v4.yaml with a hand-eye error) were
# both below their pair without the cameras: their clouds sit up to 1 cm (the D4xx's -1.9 %
# scale at 0.35-0.6 m) or, under `dex`'s random scale per image, about 1.5 cm from where their
# labels are, which is label noise; `dex` is left out for that reason.
#   CONFIG=config/gpnet_v4_calibrated.yaml RUN=runs/gpnet_v4_calibrated \
#   KEPT=checkpoints/v4/gpnet_v4_calibrated bash scripts/make_model_v4.sh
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
  view_cameras: [ideal, d435+calibrated, d455+calibrated]
