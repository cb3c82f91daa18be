# An analytic validation scene (docs/analytic.md): white marble (Jensen et al. 2001) with soft,
# wandering veins of skin1 along 30 degrees, strongly anisotropic (elongation 2.5, the light
# runs 1.6x farther along the veins than across), smooth fields of absorption, scattering and
# dipole/Burley mixture, and a fine-grained texture. The brightest lit pixels saturate.
kind: analytic
seed: 3
laser: {power: 1.0, sigma_px: 0.6}
material:
  medium: marble
  eta: 1.3
  dipole_weight: 0.6
  dipole_weight_variation: 0.2
  sigma_a_variation: 0.3
  sigma_s_variation: 0.25
  wavelength_mm: 2.0
anisotropy: {elongation: 2.5, elongation_variation: 0.2, angle_deg: 30, angle_variation_deg: 10}
veins: {medium: skin1, angle_deg: 30, period_mm: 1.1, width_mm: 0.08, turbulence: 0.4, strength: 0.7}
texture: {smooth: 0.1, fine: 0.08, fine_mm: 0.1}
decoy: {sigma_px: 1.5, brightness: 4.0, colour: [1.0, 1.0, 1.0]}
camera: {gain: 100, photons_per_unit: 3000, read_noise: 0.002, saturation: 25, output: half}
sweep:
  width_px: 32
  height_px: 32
  pixel_pitch_mm: 0.12
  jitter_px: 0.05
  repeat_fraction: 0.17
  repeat_offset_px: 0.25
  blank_frames: 3
  decoy_frames: 4
  double_spot_frames: 3
  off_field_frames: 4
  heldout: 12
  shuffle: true
