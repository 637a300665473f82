# A small 3D scene: three walls of a room, 2 m x 1 m, with a 0.3 m box on its floor; ten
# photographs of the default scene (scikit-image sample images, see third_party_notes.md) on
# the floor, the back wall (y = 1, facing -y), the left (x = 0) and right (x = 2) walls and the
# box. A texture is placed either on the floor (center, yaw_deg) or anywhere by its pose wMt
# [tx, ty, tz, tux, tuy, tuz] (metres, theta-u radians): centred on its frame's origin, width
# along its +x, first pixel row toward its +y, seen from its +z side.
#
#   z            back wall: brick | hubble_a
#   ^  left wall  +-----------------------+  right wall
#   |  hubble_b   |        [box]          |  astronaut    floor: gravel | coins
#   +-------------------------------------> x  (the cameras stand at y < 0, looking at +y)
description: a room corner with a box, ten photographs on its floor, three walls and the box
camera: {width: 640, height: 480, px: 600.0, py: 600.0, u0: 320.0, v0: 240.0}
background: 128
textures:
  # the floor, z = 0
  - {image: ../default/photos/gravel.png, center: [0.5, 0.5], width: 1.0}
  - {image: ../default/photos/coins.png, center: [1.5, 0.45], width: 1.0}
  # the back wall, y = 1, facing -y: a quarter turn about +x
  - {image: ../default/photos/brick.png, pose: [0.5, 1.0, 0.5, 1.5707963267948966, 0, 0], width: 1.0}
  - {image: ../default/photos/hubble_a.png, pose: [1.5, 1.0, 0.5, 1.5707963267948966, 0, 0], width: 1.0}
  # the left wall, x = 0, facing +x: width along +y, rows toward +z (a third of a turn about [1 1 1])
  - {image: ../default/photos/hubble_b.png, pose: [0.0, 0.5, 0.5, 1.2091995761561452, 1.2091995761561452, 1.2091995761561452], width: 1.0}
  # the right wall, x = 2, facing -x: width along -y, rows toward +z
  - {image: ../default/photos/astronaut.png, pose: [2.0, 0.5, 0.5, 1.2091995761561452, -1.2091995761561452, -1.2091995761561452], width: 1.0}
  # a 0.3 m box centred on (0.75, 0.55): top, front (facing -y), right (+x) and left (-x) sides
  - {image: ../default/photos/astronaut.png, pose: [0.75, 0.55, 0.3, 0, 0, 0], width: 0.3}
  - {image: ../default/photos/immunohistochemistry.png, pose: [0.75, 0.4, 0.15, 1.5707963267948966, 0, 0], width: 0.3}
  - {image: ../default/photos/grass.png, pose: [0.9, 0.55, 0.15, 1.2091995761561452, 1.2091995761561452, 1.2091995761561452], width: 0.3}
  - {image: ../default/photos/brick.png, pose: [0.6, 0.55, 0.15, 1.2091995761561452, -1.2091995761561452, -1.2091995761561452], width: 0.3}
acquisition:
  # the base views, listed explicitly (wMc): two rows of six, looking at the back of the room
  poses:
    - [0.3, -0.5, 0.6, -1.79263, 0.120116, -0.095746]
    - [0.58, -0.5, 0.6, -1.79579, 0.072405, -0.057641]
    - [0.86, -0.5, 0.6, -1.79739, 0.024191, -0.019246]
    - [1.14, -0.5, 0.6, -1.79739, -0.024191, 0.019246]
    - [1.42, -0.5, 0.6, -1.79579, -0.072405, 0.057641]
    - [1.7, -0.5, 0.6, -1.79263, -0.120116, 0.095746]
    - [1.7, -0.7, 0.9, -1.94647, -0.11316, 0.076805]
    - [1.42, -0.7, 0.9, -1.94955, -0.068151, 0.046182]
    - [1.14, -0.7, 0.9, -1.95111, -0.02276, 0.015411]
    - [0.86, -0.7, 0.9, -1.95111, 0.02276, -0.015411]
    - [0.58, -0.7, 0.9, -1.94955, 0.068151, -0.046182]
    - [0.3, -0.7, 0.9, -1.94647, 0.11316, -0.076805]
demo:
  # wMc 6-vectors [tx ty tz tux tuy tuz]: looking into the room, at its left and its right
  start: [0.35, -0.45, 0.65, -1.86624, 0, 0]
  goal: [1.6, -0.45, 0.65, -1.80232, -0.107752, 0.085093]
