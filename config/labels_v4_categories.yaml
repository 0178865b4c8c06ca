# labels/gpnet_v4_categories: labels/gpnet_v3_categories (the paper's 8 categories, seed 1, 50 per
# category, shape version 3, the same generator settings and splits) with the bowls' grasps
# trialled as the executing gripper opens: the jaws at the full 85 mm stroke before they close
# (GenerateConfig.open_width_by_category), not at the grasp's width + 20 mm. The depth search and
# the trials then see a rim pinch's inner finger wide open in the bowl. Every other object's
# labels are labels/gpnet_v3_categories', bit for bit (the same per-object seeds).
#   gpnet data labels config/labels_v4_categories.yaml --work data/gpnet_v4_labels --out labels/gpnet_v4_categories
generator:
  grasps_per_object: 200
  views: 0
  test_fraction: 0.15
  val_fraction: 0.05
  seed: 0
  open_width_by_category: {bowl: 0.085}
shards:
  - {name: categories, seed: 1, per_category: 50, shape_version: 3}
