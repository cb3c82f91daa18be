# The small mesh scene of CI (issue 7, docs/mesh.md "Mesh scenes"): a sphere of 4 mm radius and
# 416 vertices (edges ~0.8 mm) of an alabaster-like medium (not a measured one: near-white, its
# diffusion lengths R 2.6, G 2.4, B 2.2 mm span ~3 edges), crossed by darker veins (3x the
# absorption). Near-white, because Eq. 9 shares one fall-off between the channels: with skin1
# (diffusion lengths 3.7 / 1.4 / 0.8 mm) Eq. 9's held-out error was 0.42-0.51 against 0.27-0.36
# for the per-channel fit (docs/mesh.md "Measured"). Every vertex but the 4 held out is lit;
# synth takes ~20-25 s on 2 cores (docs/performance.md "Mesh scenes").
seed: 7
geometry:
  shape: sphere
  radius_mm: 4
  voxel_mm: 0.8
volume:
  generator: veins
  medium: {sigma_s: [0.9, 0.95, 1.0], sigma_a: [0.05, 0.06, 0.07], g: 0}
  second_medium: {sigma_s: [0.9, 0.95, 1.0], sigma_a: [0.15, 0.18, 0.21], g: 0}
  veins: {angle_deg: 30, period_mm: 3, width: 0.3, turbulence: 0.5, noise_scale_mm: 2, stretch: 3}
  eta: 1.3
laser:
  power: 1
transport:
  paths: 8000
  truth_paths: 40000
camera:
  photons_per_unit: 1.0e6
  read_noise: 1.0e-5
  output: half
mesh_sweep:
  light_stride: 1
  heldout: 4
  relight_distance: 3
