# The built-in default scenario (plan-mission with no argument plans the same thing):
# a small procedural L-shaped building, 4 drones in 2 x 2, the paper's camera.
name: small_tower
description: Built-in default - a small procedural L-shaped building, 4 drones in 2 x 2.
model:
  procedural: small_tower
