# The paper's method as written, to compare with twin_tower.yaml: slices only (no roofs), straight legs.
# Paper scenario 2: a procedural twin tower (119.14 m x 242.61 m x 669.75 m, two blocks
# joined by a bridge at 310-340 m), the paper's camera and formation (w_f 48 m, h_f 34 m).
name: twin_tower_paper
description: Faithful to the paper (slices only, straight legs) - Paper scenario 2 - procedural twin tower with a bridge near mid-height.
model:
  procedural: twin_tower
camera:
  alpha_deg: 49.4
  beta_deg: 63.0
  distance_m: 20.0
formation:
  rows: 2
  cols: 2
  overlap_w: 0.0418
  overlap_h: 0.1520
viewpoints:
  mode: paper
  overlap_w: 0.0
  overlap_h: 0.0
solver:
  name: aco-paper
  w1: 1.0
  w2: 2.0
  runs: 10
mission:
  # the tower is 670 m tall: roof viewpoints are ~690 m above the launch point
  max_alt_m: 720.0
routing:
  mode: straight
aim:
  # the paper's parallel cameras: every follower along the leader's look, a photo everywhere
  mode: parallel
