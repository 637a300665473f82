# A room corner: two walls of photographs, a textured floor and a box on it. The back wall
# (y = 2, facing -y) and the right wall (x = 2, facing -x) meet in the corner (2, 2); a gravel
# floor covers x, y in [0.4, 2]; a 0.3 m box stands on it at (1.4, 1.4), its top, its front (facing
# -y) and its left side (facing -x) textured. Photographs of the default scene (scikit-image sample
# images, see third_party_notes.md), none used twice.
#
#   y
#   ^  back wall: astronaut | hubble_a
#   +---------------------+ (2, 2)
#   |  start -> +y  [box] |  right wall: hubble_b (y > 1) | immunohistochemistry (y < 1)
#   |      goal -> +x     |
#   +---------------------> x
#
# The camera stands 0.5 m above the floor looking nearly horizontally (10 degrees down): at the
# start it faces the back wall, at the goal the right wall, a quarter turn later; the two views
# share no point. The nine base views go from one to the other along the diagonal from (0.4, 1.2)
# to (1.2, 0.4), 0.14 m and 11.25 degrees of heading apart. A camera pose (x, y, h, heading a,
# pitch b) is wMc with the optical axis (cos a cos b, sin a cos b, -sin b) and the image's x axis
# (sin a, -cos a, 0).
description: a room corner, two walls of photographs, a gravel floor and a box; start and goal a quarter turn apart
camera: {width: 640, height: 480, px: 600.0, py: 600.0, u0: 320.0, v0: 240.0}
background: 128
textures:
  # the floor, z = 0
  - {image: ../default/photos/gravel.png, center: [1.2, 1.2], width: 1.6}
  # the back wall, y = 2, facing -y: a quarter turn about +x
  - {image: ../default/photos/astronaut.png, pose: [0.5, 2.0, 0.5, 1.5707963267948966, 0, 0], width: 1.0}
  - {image: ../default/photos/hubble_a.png, pose: [1.5, 2.0, 0.5, 1.5707963267948966, 0, 0], width: 1.0}
  # the right wall, x = 2, facing -x: width along -y, rows toward +z
  - {image: ../default/photos/hubble_b.png, pose: [2.0, 1.5, 0.5, 1.2091995761561452, -1.2091995761561452, -1.2091995761561452], width: 1.0}
  - {image: ../default/photos/immunohistochemistry.png, pose: [2.0, 0.5, 0.5, 1.2091995761561452, -1.2091995761561452, -1.2091995761561452], width: 1.0}
  # the box, 0.3 m, centred on (1.4, 1.4): top, front (y = 1.25, facing -y), left (x = 1.25, facing -x)
  - {image: ../default/photos/coins.png, pose: [1.4, 1.4, 0.3, 0, 0, 0], width: 0.3}
  - {image: ../default/photos/grass.png, pose: [1.4, 1.25, 0.15, 1.5707963267948966, 0, 0], width: 0.3}
  - {image: ../default/photos/brick.png, pose: [1.25, 1.4, 0.15, 1.2091995761561452, -1.2091995761561452, -1.2091995761561452], width: 0.3}
acquisition:
  # the base views (wMc), listed explicitly
  poses:
    - [0.4000, 1.2000, 0.5000, -1.745329, 0.000000, -0.000000]  # heading 90 deg
    - [0.5000, 1.1000, 0.5000, -1.739081, 0.171285, -0.143725]  # heading 78.75 deg
    - [0.6000, 1.0000, 0.5000, -1.720312, 0.342191, -0.287133]  # heading 67.5 deg
    - [0.7000, 0.9000, 0.5000, -1.688943, 0.512335, -0.429900]  # heading 56.25 deg
    - [0.8000, 0.8000, 0.5000, -1.644842, 0.681316, -0.571692]  # heading 45 deg
    - [0.9000, 0.7000, 0.5000, -1.587826, 0.848710, -0.712153]  # heading 33.75 deg
    - [1.0000, 0.6000, 0.5000, -1.517653, 1.014064, -0.850900]  # heading 22.5 deg
    - [1.1000, 0.5000, 0.5000, -1.434030, 1.176878, -0.987518]  # heading 11.25 deg
    - [1.2000, 0.4000, 0.5000, -1.336604, 1.336604, -1.121544]  # heading 0 deg
demo:
  # wMc 6-vectors [tx ty tz tux tuy tuz]: facing the back wall (heading 91 deg), then the right
  # wall (heading -1 deg), 0.5 m up, 10 degrees down
  start: [0.3900, 1.2100, 0.5000, -1.745280, -0.015231, 0.012780]
  goal: [1.2100, 0.3900, 0.5000, -1.327263, 1.350633, -1.133315]
