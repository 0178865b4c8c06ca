# The committed label set labels/gpnet_v2 (dataset v2 without views):
#   gpnet data labels config/labels_v2.yaml --work data/gpnet_v2_labels --out labels/gpnet_v2
# random_urdfs: pybullet_data's 000-399 (000-299 train, 300-399 validation; 400-999 are reserved);
# families: 8 shape families x 150; categories: the paper's 8 x 50 (seed 1: none is a v1 object).
# Procedural shards split 80 / 5 / 15 % train / val / test per category.
generator:
  grasps_per_object: 200
  views: 0
  test_fraction: 0.15
  val_fraction: 0.05
  seed: 0
shards:
  - {name: random_urdfs, seed: 0, random_urdfs: "0-399"}
  - {name: families, seed: 0, per_family: 150}
  - {name: categories, seed: 1, per_category: 50}
