# GPNet v4: the v3 network (cheaper than v2: 512 input points, centroids 128/32/8/2, 32
# neighbours every 4th, 64 contacts at inference) fine-tuned from v2 (models/gpnet.pt) on the
# committed labels, with online views drawn through the camera models (docs/CAMERAS.md: one
# preset per view) and carried through a hand-eye error of up to 3 mm / 0.5 deg (labels kept):
#   bash scripts/make_model_v4.sh            (resumable; RUN/CONFIG/FRACTION override)
# Its pair without the cameras (the same schedule and seed): config/gpnet_v4_ideal.yaml.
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
  view_cameras: [ideal, d435, d455, dex]
  view_extrinsic_error: [0.003, 0.5]
