# The small mesh scene of CI (issue 7, docs/mesh.md "Mesh scenes"): a sphere of 4 mm radius and
# 272 vertices (edges ~1 mm) of skin1, whose diffusion lengths (R 3.7, G 1.4, B 0.8 mm) span 1-4
# edges. Every vertex but the 4 held out is lit by 8000 paths (Monte Carlo noise ~0.29 ln units
# per vertex value beyond 1.5 edges; 2000 paths gave 0.51). synth takes ~12 CPU-s
# (docs/performance.md "Mesh scenes").
seed: 7
geometry:
  shape: sphere
  radius_mm: 4
  voxel_mm: 1.0
volume:
  generator: homogeneous
  medium: skin1
  eta: 1.3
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
  heldout: 4
  relight_distance: 3
