# Every variant of the paper's Table 1, the default's 12-segment one and both dipole baselines,
# every sample in every solve (seg12_channel starts from seg8_channel's fit, model/exp_fitter.h).
# `lucent bench --set standard` measured this setting (accurate_variants_n3_all_t2) on the Pareto
# front of its eight variants at both sweep sizes; the earlier extra keys (five segment sweeps,
# stall tolerance 1e-4, 200 iterations, the dipole on every sample) cost 28-40 % more time for no
# held-out error the benchmark's sweeps resolve, and took this preset off its front
# (docs/performance.md, "Presets"; measured before seg12_channel was added).
variants: [iso_channel, iso_shared, seg4_channel, seg4_shared, seg8_channel, seg8_shared,
           seg12_channel, dipole_jensen, dipole_better]
fitting:
  max_terms: 3
  sample_budget: all          # every sample its own row (radial bins: ~4x faster fits, docs/fitters.md)
