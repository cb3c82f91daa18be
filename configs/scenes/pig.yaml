# A veined pig (issue 7, the paper's alabaster pig of Section 5): the blobby pig of
# synth/level_set.h, 40 mm long, at 1.3 mm voxels (1686 vertices, edges ~1.2 mm; adaptivity
# would thin it further but leaves a few open seams on the pig, docs/mesh.md). The medium is
# near-white like the paper's alabaster (not a measured medium; diffusion lengths R 4.3, G 3.8,
# B 3.4 mm, ~3 edges), crossed by veins of 3x its absorption. Near-white because Eq. 9 shares one
# fall-off between the channels and a sample needs every channel above the noise: with skin-like
# scattering and ketchup veins the red tail was lost (docs/mesh.md "Measured"). Every vertex but
# the 8 held out is lit, 8000 paths each; the relight truth puts a point light behind the pig
# (-z) and one beside it (+x). synth takes ~4 minutes on 2 cores.
seed: 3
geometry:
  shape: pig
  length_mm: 40
  voxel_mm: 1.3
volume:
  generator: veins
  medium: {sigma_s: [0.9, 0.95, 1.0], sigma_a: [0.02, 0.025, 0.03], g: 0}
  second_medium: {sigma_s: [0.9, 0.95, 1.0], sigma_a: [0.06, 0.075, 0.09], g: 0}
  eta: 1.3
  voxel_mm: 0.25
  veins: {angle_deg: 20, period_mm: 8, width: 0.25, turbulence: 0.5, noise_scale_mm: 5, stretch: 3}
laser:
  power: 1
transport:
  paths: 8000
  truth_paths: 100000
camera:
  photons_per_unit: 1.0e6
  read_noise: 1.0e-5
  output: half
mesh_sweep:
  light_stride: 1
  heldout: 8
  relight_distance: 3
