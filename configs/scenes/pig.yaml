# A veined pig (issue 7, the paper's alabaster pig of Section 5): the blobby pig of
# synth/level_set.h, 40 mm long, at 1 mm voxels with adaptivity 0.1 (~1100 vertices, irregular
# triangles as a scanned mesh has), filled with skin1 crossed by veins of ketchup. Every vertex
# but the 8 held out is lit; the relight truth puts a point light behind the pig (-z) and one
# beside it (+x). synth takes a few minutes on 2 cores (docs/performance.md "Mesh scenes").
seed: 3
geometry:
  shape: pig
  length_mm: 40
  voxel_mm: 1.0
  adaptivity: 0.1
volume:
  generator: veins
  medium: skin1
  second_medium: ketchup
  eta: 1.3
  voxel_mm: 0.25
  veins: {angle_deg: 20, period_mm: 8, width: 0.25, turbulence: 0.5, noise_scale_mm: 5, stretch: 3}
laser:
  power: 1
transport:
  paths: 3000
  truth_paths: 100000
camera:
  photons_per_unit: 1.0e6
  read_noise: 1.0e-5
  output: half
mesh_sweep:
  light_stride: 1
  heldout: 8
  relight_distance: 3
