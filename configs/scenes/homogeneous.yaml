# One homogeneous medium: marble of Jensen et al. 2001's measured media (model/dipole.h; a walk
# per colour channel, closed-form free flights). 16 x 16 px of 0.2 mm, lit at every pixel: about 2 minutes on 2 cores
# (marble absorbs little, so its walks are long).
seed: 1
volume:
  generator: homogeneous
  medium: marble
  eta: 1.5
transport:
  paths: 18000
laser:
  sigma_mm: 0.16      # 0.8 px: the reflection covers a few pixels
camera:
  photons_per_unit: 2.0e5
  read_noise: 5.0e-5
  saturation: 60000
  output: half
sweep:
  width_px: 16
  height_px: 16
  pixel_pitch_mm: 0.2
  jitter_px: 0.05
  heldout: 4
