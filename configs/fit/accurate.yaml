# Every variant of the paper's Table 1 plus both dipole baselines, with more sweeps over the
# direction segments, a tighter stall rule, and every sample in every solve.
variants: [iso_channel, iso_shared, seg4_channel, seg4_shared, seg8_channel, seg8_shared,
           dipole_jensen, dipole_better]
fitting:
  max_terms: 3
  segment_sweeps: 5
  stall_tolerance: 0.0001
  max_iterations: 200
  sample_budget: all          # every sample its own row (about 5x the time of radial bins)
dipole:
  radial_bins: 0
