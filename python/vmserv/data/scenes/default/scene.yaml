# The default vmserv scene: eight photographs (scikit-image sample images, see
# third_party_notes.md) lying on the plane z = 0 in a U shape, like the experiment of the paper.
# The arms of the U are 1.085 m apart, wider than the camera's footprint (0.85 m x 0.64 m at
# 0.8 m): the straight route from the start (over the top of the left arm) to the goal (over the
# top of the right arm) crosses an empty area; a path through the image base goes around via the
# bottom row. Photographs are 0.52 m wide (about 1 mm per texel).
#
#   y
#   ^  hubble_b    .   .   .   .    coins
#   |  brick       .   empty   .    astronaut      (brick turned by 90 degrees)
#   |  gravel  immunohisto.  hubble_a  grass
#   +--------------------------------------> x
description: U-shaped layout of eight photographs around an empty area
camera: {width: 640, height: 480, px: 600.0, py: 600.0, u0: 320.0, v0: 240.0}
background: 128
textures:
  # bottom row, y in [0, 0.52]
  - {image: photos/gravel.png, center: [0.26, 0.26], width: 0.52}
  - {image: photos/immunohistochemistry.png, center: [0.795, 0.26], width: 0.52}
  - {image: photos/hubble_a.png, center: [1.33, 0.26], width: 0.52}
  - {image: photos/grass.png, center: [1.865, 0.26], width: 0.52}
  # left arm, x in [0, 0.52]
  - {image: photos/brick.png, center: [0.26, 0.795], width: 0.52, yaw_deg: 90}
  - {image: photos/hubble_b.png, center: [0.26, 1.33], width: 0.52}
  # right arm, x in [1.605, 2.125]
  - {image: photos/astronaut.png, center: [1.865, 0.795], width: 0.52}
  - {image: photos/coins.png, center: [1.865, 1.28], width: 0.52}
acquisition:
  height: 0.8
  spacing: 0.2
  position_jitter: 0.02
  height_jitter: 0.03
  yaw_jitter_deg: 10.0
  tilt_jitter_deg: 5.0
  min_coverage: 0.15
  seed: 0
demo:
  # wMc 6-vectors [tx ty tz tux tuy tuz] (metres, theta-u radians): looking straight down.
  start: [0.26, 1.30, 0.8, 3.14159265, 0.0, 0.0]
  goal: [1.865, 1.30, 0.8, 3.14159265, 0.0, 0.0]
