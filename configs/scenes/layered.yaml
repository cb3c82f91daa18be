# A thin layer (0.15 mm) of ketchup over a bulk of whole milk (Jensen et al. 2001's measured media, model/dipole.h), lit
# at 30 degrees: the red top layer absorbs green and blue near the spot, the milk carries red
# far. A finite slab of 3 mm, so light also leaves through the bottom.
seed: 3
volume:
  generator: layered
  medium: whole milk
  second_medium: ketchup
  layered: {layer_thickness_mm: 0.15}
  eta: 1.35
  thickness_mm: 3.0
  voxel_mm: 0.05
  extent_mm: [3.2, 3.2, 3.0]
laser:
  incidence_deg: 30
  sigma_mm: 0.16      # 0.8 px: the reflection covers a few pixels
transport:
  paths: 30000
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
