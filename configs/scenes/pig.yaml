# A veined pig (issue 7, the paper's alabaster pig of Section 5): the blobby pig of
# synth/level_set.h, 40 mm long, at 1.3 mm voxels (1686 vertices, edges ~1.2 mm; adaptivity
# would thin it further but leaves a few open seams on the pig, docs/mesh.md). The medium is
# skin1's scattering with less absorption, so that the diffusion lengths, R 3.7, G 2.4,
# B 1.7 mm, span 1.5-3 edges in every channel, crossed by veins of ketchup. Every vertex but the
# 8 held out is lit by 8000 paths (Monte Carlo noise ~0.37 ln units per vertex value beyond 1.5
# edges); the relight truth puts a point light behind the pig (-z) and one beside it (+x). synth
# takes ~100 CPU-s (docs/performance.md "Mesh scenes").
seed: 3
geometry:
  shape: pig
  length_mm: 40
  voxel_mm: 1.3
volume:
  generator: veins
  medium: {sigma_s: [0.74, 0.88, 1.01], sigma_a: [0.032, 0.06, 0.1], g: 0}
  second_medium: ketchup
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
