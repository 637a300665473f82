# Lamps on: more light, lifted mid-tones (gamma < 1), highlights clipping at 255.
conditions:
  lighting: {gain: 1.3, bias: 15, gamma: 0.8}
