# Skin1 with veins of ketchup (both of Jensen et al. 2001's measured media, model/dipole.h) along
# 30 degrees: the veins absorb green and blue, so the subsurface highlight is elongated along them.
# Every fourth pixel is lit (a sparse sweep of 7 x 7 spots over 32 x 32 px of 0.1 mm; a spot
# between them is predicted with the nearest lit point's model), two thirds repeated slightly
# off-centre, and a few frames without a spot. The grid reaches 3 diffusion lengths of ketchup's
# red (4.76 mm; skin1's red 3.68 mm) beyond the 3.2 mm field on every side and as deep
# (synth/scene.h VolumeCoversItsLight: beyond the grid its outermost voxels would repeat);
# marble, whose red reaches 8.5 mm, would need 54 mm of grid.
seed: 2
volume:
  generator: veins
  medium: skin1
  second_medium: ketchup
  eta: 1.3
  voxel_mm: 0.1
  origin_mm: [-14.5, -14.5]
  extent_mm: [32.2, 32.2, 14.5]
  veins: {angle_deg: 30, period_mm: 1.0, width: 0.35, turbulence: 0.5, noise_scale_mm: 1.0, stretch: 4}
laser:
  incidence_deg: 0
  sigma_mm: 0.08      # 0.8 px: the reflection covers a few pixels
transport:
  paths: 40000
camera:
  photons_per_unit: 2.0e5
  read_noise: 5.0e-5
  saturation: 60000
  output: half
sweep:
  width_px: 32
  height_px: 32
  pixel_pitch_mm: 0.1
  step_px: 4
  margin_px: 2
  jitter_px: 0.05
  repeat_fraction: 0.6
  repeat_offset_px: 0.25
  blank_frames: 3
  heldout: 4
