# A quick look: the isotropic and 8-segment shared fall-off models (Eq. 5), two terms.
variants: [iso_shared, seg8_shared]
fitting:
  max_terms: 2
  segment_sweeps: 2
  stall_tolerance: 0.003
