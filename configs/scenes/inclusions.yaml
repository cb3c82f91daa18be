# Apple (Jensen et al. 2001's measured media, model/dipole.h) with 40 random spheres of ketchup, 0.1-0.3 mm in radius:
# dark red spots under the surface. 16 x 16 px of 0.2 mm, every pixel lit.
seed: 4
volume:
  generator: inclusions
  medium: apple
  second_medium: ketchup
  inclusions: {count: 40, min_radius_mm: 0.1, max_radius_mm: 0.3}
  eta: 1.3
  voxel_mm: 0.05
  extent_mm: [3.2, 3.2, 2.0]
transport:
  paths: 30000
laser:
  sigma_mm: 0.16      # 0.8 px: the reflection covers a few pixels
camera:
  reflection_gain: 50  # the lit pixel rig-bright (synth/camera.h), so spots locate to ~0.02 px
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
