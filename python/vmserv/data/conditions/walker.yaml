# People walking through the view: a 0.15 m wide figure 0.4 m in front of the camera (about a
# third of the view wide) crossing the start view, and another crossing the goal view, each from
# left to right and back every 200 steps. Their poses are in the start (goal) camera's frame
# (z forward, x right, y down; the half-turn about x faces the figure toward the camera, upright),
# so that they cross the first and the last views of any scene.
conditions:
  occluders:
    - image: people/walker.png
      width: 0.15
      from: [-0.45, 0.0, 0.4, 3.141592653589793, 0, 0]
      to: [0.45, 0.0, 0.4, 3.141592653589793, 0, 0]
      steps: 100
      frame: start
    - image: people/walker.png
      width: 0.15
      from: [-0.45, 0.0, 0.4, 3.141592653589793, 0, 0]
      to: [0.45, 0.0, 0.4, 3.141592653589793, 0, 0]
      steps: 100
      frame: goal
