# An analytic validation scene (docs/analytic.md): skin1 (Jensen et al. 2001) with isotropic
# profiles over smoothly varying absorption, scattering and dipole/Burley mixture and a smooth
# texture with fine structure. 32 x 32 px of 0.2 mm (red diffusion length 3.7 mm).
kind: analytic
seed: 11
laser: {power: 1.0, sigma_px: 0.6}
material:
  medium: skin1
  dipole_weight: 0.5
  dipole_weight_variation: 0.2
  sigma_a_variation: 0.3
  sigma_s_variation: 0.2
  wavelength_mm: 3.0
texture: {smooth: 0.1, fine: 0.05, fine_mm: 0.4}
camera: {gain: 100, photons_per_unit: 3000, read_noise: 0.002, saturation: 60000, output: half}
sweep:
  width_px: 32
  height_px: 32
  pixel_pitch_mm: 0.2
  jitter_px: 0.05
  repeat_fraction: 0.17
  repeat_offset_px: 0.25
  blank_frames: 4
  decoy_frames: 4
  double_spot_frames: 4
  off_field_frames: 4
  heldout: 8
  shuffle: true
