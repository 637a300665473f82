# A corridor's ceiling seen by a mobile robot: the eight photographs of the default scene
# (scikit-image sample images, see third_party_notes.md), 1 m wide, stuck 2.4 m up facing down
# along an L: a leg along +y at x = 0.5 (y from -0.5 to 4.5), then a leg along +x at y = 4
# (x from 1 to 4). A ceiling photograph has the pose [x, y, 2.4, pi, 0, 0] (wMt, a half-turn
# about +x): it faces -z, its width along world +x, its first pixel row toward world -y, so that
# an upward-looking camera with pose [x, y, 0.3, 0, 0, 0] sees it as in its file, never mirrored.
#
# The camera looks straight up from 0.3 m above the floor (2.1 m below the ceiling); its +y axis
# is the base's forward direction, so yaw 0 drives along +y and yaw -pi/2 along +x. The route:
# start at (0.5, 0) heading +y, 4 m to the corner (0.5, 4), a quarter turn, 2.5 m to the goal
# (3, 4) heading +x: 6.5 m. The camera's footprint on the ceiling is 2.24 m x 1.68 m: the start
# view sees gravel and brick, the goal view immunohistochemistry and coins.
#
#   y
#   ^  astronaut  hubble_b  immunohisto.  coins     (y = 4)
#   |  grass
#   |  hubble_a
#   |  brick
#   |  gravel                                        (y = 0)
#   +--------------------------------------------> x  (seen from below: +x to the right)
description: an L-shaped corridor ceiling 2.4 m up, eight photographs, an upward-looking camera
camera: {width: 640, height: 480, px: 600.0, py: 600.0, u0: 320.0, v0: 240.0}
background: 128
textures:
  # leg A, along +y at x = 0.5
  - {image: ../default/photos/gravel.png, pose: [0.5, 0.0, 2.4, 3.141592653589793, 0, 0], width: 1.0}
  - {image: ../default/photos/brick.png, pose: [0.5, 1.0, 2.4, 3.141592653589793, 0, 0], width: 1.0}
  - {image: ../default/photos/hubble_a.png, pose: [0.5, 2.0, 2.4, 3.141592653589793, 0, 0], width: 1.0}
  - {image: ../default/photos/grass.png, pose: [0.5, 3.0, 2.4, 3.141592653589793, 0, 0], width: 1.0}
  - {image: ../default/photos/astronaut.png, pose: [0.5, 4.0, 2.4, 3.141592653589793, 0, 0], width: 1.0}
  # leg B, along +x at y = 4
  - {image: ../default/photos/hubble_b.png, pose: [1.5, 4.0, 2.4, 3.141592653589793, 0, 0], width: 1.0}
  - {image: ../default/photos/immunohistochemistry.png, pose: [2.5, 4.0, 2.4, 3.141592653589793, 0, 0], width: 1.0}
  - {image: ../default/photos/coins.png, pose: [3.5, 4.0, 2.4, 3.141592653589793, 0, 0], width: 1.0}
acquisition:
  # the base views (wMc), listed explicitly: every 0.5 m along the route, looking straight up;
  # at the corner the camera turns in place by -45 and -90 degrees
  poses:
    - [0.5, 0, 0.3, 0, 0, 0]
    - [0.5, 0.5, 0.3, 0, 0, 0]
    - [0.5, 1, 0.3, 0, 0, 0]
    - [0.5, 1.5, 0.3, 0, 0, 0]
    - [0.5, 2, 0.3, 0, 0, 0]
    - [0.5, 2.5, 0.3, 0, 0, 0]
    - [0.5, 3, 0.3, 0, 0, 0]
    - [0.5, 3.5, 0.3, 0, 0, 0]
    - [0.5, 4, 0.3, 0, 0, 0]
    - [0.5, 4, 0.3, 0, 0, -0.7853981633974483]
    - [0.5, 4, 0.3, 0, 0, -1.5707963267948966]
    - [1, 4, 0.3, 0, 0, -1.5707963267948966]
    - [1.5, 4, 0.3, 0, 0, -1.5707963267948966]
    - [2, 4, 0.3, 0, 0, -1.5707963267948966]
    - [2.5, 4, 0.3, 0, 0, -1.5707963267948966]
    - [3, 4, 0.3, 0, 0, -1.5707963267948966]
demo:
  # wMc 6-vectors [tx ty tz tux tuy tuz]: the start of leg A heading +y, the end of leg B
  # heading +x
  start: [0.5, 0.0, 0.3, 0, 0, 0]
  goal: [3.0, 4.0, 0.3, 0, 0, -1.5707963267948966]
