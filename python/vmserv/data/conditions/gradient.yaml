# A window's light falling off across the scene: each texel at world point p times 1 + g.p, g per
# metre; the light is the memory's at the world origin and falls off away from it, to 74 % at
# the far corner of the default scene and 45 % at the ceiling's goal, 4.6 m away. (A gradient
# that brightens soon saturates: 1.9 times at the ceiling's goal clips most of its texels to 255.)
conditions:
  gradient: [-0.05, -0.1, 0.0]
