# Skin2 (Jensen et al. 2001's measured media, model/dipole.h) with random spheres of ketchup,
# 0.15-0.35 mm in radius, about 2 per mm^3: dark red spots under the surface. 16 x 16 px of 0.2 mm,
# every pixel lit. The grid reaches 3 diffusion lengths of skin2's red (4.81 mm) beyond the 3.2 mm
# field on every side and as deep (synth/scene.h VolumeCoversItsLight); apple, whose red reaches
# 7 mm, would need 45 mm of grid.
seed: 4
volume:
  generator: inclusions
  medium: skin2
  second_medium: ketchup
  inclusions: {count: 30000, min_radius_mm: 0.15, max_radius_mm: 0.35}
  eta: 1.3
  voxel_mm: 0.1
  origin_mm: [-14.5, -14.5]
  extent_mm: [32.2, 32.2, 14.5]
transport:
  paths: 30000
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
