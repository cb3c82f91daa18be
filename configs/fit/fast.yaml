# A quick look: one isotropic profile per channel (Eq. 1) with two terms, on 32 radial bins.
# `lucent bench` measured this on its Pareto front of held-out error against time (it dominated
# the earlier fast preset, iso_shared + seg8_shared); anisotropic fits need the default.
variants: [iso_channel]
fitting:
  max_terms: 2
  stall_tolerance: 0.003
  radial_bins: 32
