# Paper scenario 1 planned for a windy day: turtle_tower.yaml with its sorties budgeted
# for a 6 m/s wind (vehicle.design_wind_m_s: each second counted at the current of
# cruising into it, so the sorties are shorter). Fly it in that wind with
# `fly-mission OUT --sim --wind 6@45`; turtle_tower.yaml's calm-air sorties end on the
# battery failsafe there.
# The Turtle Tower model from ../shared/models (y-up STL, file units).
# The authors scale it by 3 and turn it to z-up with v' = 3 v Rx Rz: up_axis y maps
# (x, y, z) -> (x, -z, y) (Rx) and rotate_z_deg 180 is Rz. Extents: 150 x 210 x 231 m.
name: turtle_tower_windy
description: Paper scenario 1 - the Turtle Tower (authors' model1.stl), 4 drones in 2 x 2, sorties budgeted for 6 m/s of wind.
model:
  path: ../../shared/models/turtle_tower_raw.stl
  units: m
  up_axis: y
  scale: 3.0
  rotate_z_deg: 180.0
  ground: true
camera:
  alpha_deg: 49.4
  beta_deg: 63.0
  distance_m: 20.0
formation:
  rows: 2
  cols: 2
viewpoints:
  mode: full
solver:
  name: aco
  runs: 10
mission:
  # the tower is 231 m tall: the top layers fly ~250 m above the launch point
  max_alt_m: 300.0
vehicle:
  design_wind_m_s: 6.0
