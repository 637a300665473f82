# The corner scene's room (two walls of photographs, a gravel floor, a box; see ../corner) driven
# through by a forward-looking camera on a mobile base: the camera, 0.5 m up and 10 degrees down,
# goes along a quarter circle of radius 0.6 m about (1.0, 0.5), looking ahead along it: at the
# start (0.4, 0.5) it faces the back wall (heading 90 deg), at the goal (1.0, 1.1) the right wall
# (heading 0), a quarter turn later. Nine base views along the arc, 11.25 degrees apart; the start
# and the goal are one degree of arc off the first and the last.
description: the corner's room, a quarter-circle drive from facing the back wall to facing the right wall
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
    - [0.4000, 0.5000, 0.5000, -1.745329, 0.000000, -0.000000]  # heading 90 deg
    - [0.4115, 0.6171, 0.5000, -1.739081, 0.171285, -0.143725]  # heading 78.75 deg
    - [0.4457, 0.7296, 0.5000, -1.720312, 0.342191, -0.287133]  # heading 67.5 deg
    - [0.5011, 0.8333, 0.5000, -1.688943, 0.512335, -0.429900]  # heading 56.25 deg
    - [0.5757, 0.9243, 0.5000, -1.644842, 0.681316, -0.571692]  # heading 45 deg
    - [0.6667, 0.9989, 0.5000, -1.587826, 0.848710, -0.712153]  # heading 33.75 deg
    - [0.7704, 1.0543, 0.5000, -1.517653, 1.014064, -0.850900]  # heading 22.5 deg
    - [0.8829, 1.0885, 0.5000, -1.434030, 1.176878, -0.987518]  # heading 11.25 deg
    - [1.0000, 1.1000, 0.5000, -1.336604, 1.336604, -1.121544]  # heading 0 deg
demo:
  start: [0.4001, 0.4895, 0.5000, -1.745280, -0.015231, 0.012780]
  goal: [1.0105, 1.0999, 0.5000, -1.327263, 1.350633, -1.133315]
