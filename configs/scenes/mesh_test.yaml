# The small mesh scene of CI (issue 7, docs/mesh.md "Mesh scenes"): a sphere of 4 mm radius and
# 416 vertices (edges ~0.8 mm) of skin1, whose diffusion lengths (R 3.7, G 1.4, B 0.8 mm) span a
# few edges. Every vertex but the 4 held out is lit; synth takes ~10 s on 2 cores
# (docs/performance.md "Mesh scenes").
seed: 7
geometry:
  shape: sphere
  radius_mm: 4
  voxel_mm: 0.8
volume:
  generator: homogeneous
  medium: skin1
  eta: 1.3
laser:
  power: 1
transport:
  paths: 2000
  truth_paths: 40000
camera:
  photons_per_unit: 1.0e6
  read_noise: 1.0e-5
  output: half
mesh_sweep:
  light_stride: 1
  heldout: 4
  relight_distance: 3
