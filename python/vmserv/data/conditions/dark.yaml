# A dim afternoon: less light, darker shadows (gamma > 1 darkens the mid-tones).
conditions:
  lighting: {gain: 0.6, bias: 10, gamma: 1.4}
