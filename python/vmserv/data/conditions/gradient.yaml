# A window's light falling across the scene: each texel at world point p times 1 + g.p (per metre).
conditions:
  gradient: [0.25, 0.35, 0.0]
