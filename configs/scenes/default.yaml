# The built-in default scene of `lucent synth` and `lucent demo` (compiled in): a 32 x 32 px
# marble patch with veins, lit at every pixel. Sized to simulate in about a minute on 2 cores.
seed: 1
volume:
  generator: veins
  medium: marble
  second_medium: {name: apple}
  eta: 1.3
  voxel_mm: 0.05
  extent_mm: [3.2, 3.2, 2.0]
  veins: {angle_deg: 30, period_mm: 1.2, width: 0.3, turbulence: 0.5, noise_scale_mm: 1.0, stretch: 4}
laser:
  incidence_deg: 0
  sigma_mm: 0.03
  power: 1.0
transport:
  paths: 20000
camera:
  exposure: 1.0
  photons_per_unit: 2.0e5
  read_noise: 2.0e-5
  saturation: 60000
  output: half
sweep:
  width_px: 32
  height_px: 32
  pixel_pitch_mm: 0.1
  jitter_px: 0.05
  heldout: 8
