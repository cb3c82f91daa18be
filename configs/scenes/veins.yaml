# Marble with veins of skin1 (both of Jensen et al. 2001's measured media, model/dipole.h) along
# 30 degrees: the subsurface highlight is elongated along the veins. Every fourth pixel is lit (a sparse sweep of
# 8 x 8 spots over 32 x 32 px of 0.1 mm, which the fit interpolates), two thirds repeated
# slightly off-centre, and a few frames without a spot.
seed: 2
volume:
  generator: veins
  medium: marble
  second_medium: skin1
  eta: 1.3
  voxel_mm: 0.05
  extent_mm: [3.2, 3.2, 2.0]
  veins: {angle_deg: 30, period_mm: 1.0, width: 0.35, turbulence: 0.5, noise_scale_mm: 1.0, stretch: 4}
laser:
  incidence_deg: 0
  sigma_mm: 0.08      # 0.8 px: the reflection covers a few pixels
transport:
  paths: 40000
camera:
  reflection_gain: 50  # the lit pixel rig-bright (synth/camera.h), so spots locate to ~0.02 px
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
