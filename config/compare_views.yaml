# Online views vs stored views on labels/gpnet_v2, same seed and schedule (issue 30):
#   gpnet train --data labels/gpnet_v2 --config config/compare_views.yaml --out runs/cmp_online
#   gpnet train --data labels/gpnet_v2 --config config/compare_views_stored.yaml --out runs/cmp_stored
# (defaults: GPNetConfig, TrainConfig; a file names only what it changes)
model: {}
train:
  steps: 800
  val_every: 400
  checkpoint_every: 200
  val_objects: 48
  seed: 3
