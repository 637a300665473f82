# The building's loop, taught counter-clockwise from (2, 0) heading +x back to the same
# place (44 m): `vmserv teach building --route route.yaml --robot mobile --out TEACH`.
speed: 0.5
height: 0.3
waypoints:
  - [2.0, 0.0]
  - [12.0, 0.0]
  - [12.0, 6.0]
  - [8.0, 6.0]
  - [8.0, 10.0]
  - [0.0, 10.0]
  - [0.0, 0.0]
  - [2.0, 0.0]
