# An analytic validation scene (docs/analytic.md): apple flesh (Jensen et al. 2001's measured
# apple) whose reach differs 3.7x between red (diffusion length 7.0 mm) and blue (1.9 mm), with
# smoothly varying absorption, scattering and dipole/Burley mixture, a mild elongation and a
# per-channel blotchy texture with fine pores. 32 x 32 px of 0.1 mm: the red tail spans the field.
kind: analytic
seed: 5
laser: {power: 1.0, sigma_px: 0.6}
material:
  medium: apple
  eta: 1.35
  dipole_weight: 0.5
  dipole_weight_variation: 0.25
  sigma_a_variation: 0.4
  sigma_s_variation: 0.2
  wavelength_mm: 2.5
anisotropy: {elongation: 1.3, elongation_variation: 0.1, angle_deg: 60, angle_variation_deg: 20}
texture: {smooth: 0.2, fine: 0.1, fine_mm: 0.15}
decoy: {sigma_px: 1.0, brightness: 3.0, colour: [1.0, 0.95, 0.85]}
camera: {gain: 100, photons_per_unit: 3000, read_noise: 0.002, saturation: 60000, output: half}
sweep:
  width_px: 32
  height_px: 32
  pixel_pitch_mm: 0.1
  jitter_px: 0.05
  repeat_fraction: 0.17
  repeat_offset_px: 0.25
  blank_frames: 4
  decoy_frames: 4
  double_spot_frames: 3
  off_field_frames: 3
  heldout: 8
  shuffle: true
