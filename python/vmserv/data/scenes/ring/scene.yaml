# A ring of eight photographs around an empty square: two routes around an obstacle. The
# photographs of the default scene (scikit-image sample images, see third_party_notes.md), 0.52 m
# wide, lie on z = 0 on a 3 x 3 grid of pitch 0.7 m with its centre left empty. The hole is wider
# than the camera's footprint (0.85 m x 0.64 m at 0.8 m): a view over it sees no photograph, and
# the gap left between two corner photographs when the one between them is gone (0.88 m) is wider
# too. From the start (over brick, the left photograph) to the goal (over grass, the right one) a
# path goes either over the top row or over the bottom row; the two views share no point.
#
#   y
#   ^  hubble_b  coins       astronaut      (y = 1.7)
#   |  brick     (empty)     grass          (y = 1.0)
#   |  gravel    immunohisto. hubble_a      (y = 0.3)
#   +---------------------------------------> x   (x = 0.3, 1.0, 1.7)
#
# A texture's index (for `removed: [k]` of run conditions, docs/conditions.md) is its place in
# the list below: 5 is coins, on the top route; 1 is immunohistochemistry, on the bottom route.
description: a ring of eight photographs around an empty square, two routes from start to goal
camera: {width: 640, height: 480, px: 600.0, py: 600.0, u0: 320.0, v0: 240.0}
background: 128
textures:
  - {image: ../default/photos/gravel.png, center: [0.3, 0.3], width: 0.52}
  - {image: ../default/photos/immunohistochemistry.png, center: [1.0, 0.3], width: 0.52}
  - {image: ../default/photos/hubble_a.png, center: [1.7, 0.3], width: 0.52}
  - {image: ../default/photos/brick.png, center: [0.3, 1.0], width: 0.52}
  - {image: ../default/photos/grass.png, center: [1.7, 1.0], width: 0.52}
  - {image: ../default/photos/coins.png, center: [1.0, 1.7], width: 0.52}
  - {image: ../default/photos/hubble_b.png, center: [0.3, 1.7], width: 0.52}
  - {image: ../default/photos/astronaut.png, center: [1.7, 1.7], width: 0.52}
acquisition:
  # the base views (wMc), listed explicitly: every 0.233 m (a third of the pitch) around the ring from the start, over
  # the top row, down the right column, back over the bottom row; looking straight down from 0.8 m
  poses:
    - [0.3000, 1.0000, 0.8, 3.141592653589793, 0, 0]
    - [0.3000, 1.2333, 0.8, 3.141592653589793, 0, 0]
    - [0.3000, 1.4667, 0.8, 3.141592653589793, 0, 0]
    - [0.3000, 1.7000, 0.8, 3.141592653589793, 0, 0]
    - [0.5333, 1.7000, 0.8, 3.141592653589793, 0, 0]
    - [0.7667, 1.7000, 0.8, 3.141592653589793, 0, 0]
    - [1.0000, 1.7000, 0.8, 3.141592653589793, 0, 0]
    - [1.2333, 1.7000, 0.8, 3.141592653589793, 0, 0]
    - [1.4667, 1.7000, 0.8, 3.141592653589793, 0, 0]
    - [1.7000, 1.7000, 0.8, 3.141592653589793, 0, 0]
    - [1.7000, 1.4667, 0.8, 3.141592653589793, 0, 0]
    - [1.7000, 1.2333, 0.8, 3.141592653589793, 0, 0]
    - [1.7000, 1.0000, 0.8, 3.141592653589793, 0, 0]
    - [1.7000, 0.7667, 0.8, 3.141592653589793, 0, 0]
    - [1.7000, 0.5333, 0.8, 3.141592653589793, 0, 0]
    - [1.7000, 0.3000, 0.8, 3.141592653589793, 0, 0]
    - [1.4667, 0.3000, 0.8, 3.141592653589793, 0, 0]
    - [1.2333, 0.3000, 0.8, 3.141592653589793, 0, 0]
    - [1.0000, 0.3000, 0.8, 3.141592653589793, 0, 0]
    - [0.7667, 0.3000, 0.8, 3.141592653589793, 0, 0]
    - [0.5333, 0.3000, 0.8, 3.141592653589793, 0, 0]
    - [0.3000, 0.3000, 0.8, 3.141592653589793, 0, 0]
    - [0.3000, 0.5333, 0.8, 3.141592653589793, 0, 0]
    - [0.3000, 0.7667, 0.8, 3.141592653589793, 0, 0]
demo:
  # wMc 6-vectors [tx ty tz tux tuy tuz]: over brick and over grass, looking straight down
  start: [0.32, 1.02, 0.8, 3.141592653589793, 0, 0]
  goal: [1.68, 0.98, 0.8, 3.141592653589793, 0, 0]
