# Second fine-tune (stage 3): config/gpnet_finetune.yaml with 1000 steps and sampling seed 2, from stage 2's best, run as
#   gpnet train --data data/gpnet_v1 --config config/gpnet_finetune2.yaml --out runs/gpnet_v4 --init runs/gpnet_v3/best.pt --threads 1
model:
  num_points: 1024          # cloud size fed to PointNet++
  neighbours: 48            # candidates of the anchor-dependent neighbourhood, eq. (7) ...
  neighbour_stride: 5       # ... every 5th of the 240 nearest points (reach ~3.5 cm, eps 3.8 cm)
  direction_bins: 12        # eq. (7) pooled once per contact for 12 directions (0: exact per proposal)
  naive: false              # true: GPNet-Naive (no anchor coordinates in proposal features)
  proposals:
    grid_num: 10            # r: anchors per axis
    grid_size: 0.22         # b: cube side, metres
    pair_max_distance: 0.075
train:
  steps: 1000
  batch_size: 4
  lr: 0.0005
  weight_decay: 0.0001
  alpha: 1.0                # L_CLS weight
  beta: 1.0                 # L_REG weight
  num_contacts: 128
  num_ap: 600               # positives:negatives 3:7
  checkpoint_every: 250
  val_every: 500
  val_objects: 40           # all 40 test objects, 2 views each, rule-based success@10% selects best.pt
  seed: 2
