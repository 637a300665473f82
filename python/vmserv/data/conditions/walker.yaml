# Someone walking through the first views: a 0.15 m wide figure 0.4 m in front of the start
# camera (about a third of the view wide), crossing it from left to right and back every 300
# steps. Its poses are in the start camera's frame (z forward, x right, y down; the half-turn
# about x faces it toward the camera, upright), so that it crosses the first view of any scene.
conditions:
  occluders:
    - image: people/walker.png
      width: 0.15
      from: [-0.45, 0.0, 0.4, 3.141592653589793, 0, 0]
      to: [0.45, 0.0, 0.4, 3.141592653589793, 0, 0]
      steps: 150
      frame: start
