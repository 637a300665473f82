# All at once: a darker light reached over the first 200 steps, the falloff of gradient.yaml, a
# noisier camera, and the walkers of walker.yaml.
conditions:
  lighting: {gain: 0.65, bias: 10, gamma: 1.3}
  lighting_steps: 200
  gradient: [-0.05, -0.1, 0.0]
  noise_std: 3.0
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
