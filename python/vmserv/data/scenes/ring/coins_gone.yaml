# Run conditions for the ring scene (docs/conditions.md, "Replanning"): the photograph in the
# middle of the top route (coins, texture 5 of scene.yaml) is gone when the robot comes back.
# The gap it leaves between the top row's corner photographs (0.88 m) is wider than the camera's
# footprint: the top route is cut, and a run planned over it must replan over the bottom row.
#
#   vmserv demo --robot camera --scene ring --conditions python/vmserv/data/scenes/ring/coins_gone.yaml
conditions:
  removed: [5]
