# A noisier camera: Gaussian noise of 4 grey levels, new each frame.
conditions:
  noise_std: 4.0
