# The default fit (what `lucent fit` does without --config), spelled out. Keys mirror the
# Options structs (nodes/fit_config.h); absent keys keep their defaults; unknown keys are errors.
variants: [iso_channel, iso_shared, seg8_shared, seg12_channel, dipole_jensen]
binning:
  noise_threshold: 1.5        # samples must stand 1.5 noise floors above zero (docs/fitters.md)
  cut_at_reach: true          # ... and lie inside their channel's reach (docs/fitters.md)
fitting:
  max_terms: 3                # n of Eq. 1
  outlier_sigmas: 5
  isotropy_test: true         # skip anisotropic fits where the samples show no direction
  merge_identical_channels: true
  sample_budget: radial_bins  # solves see samples averaged in 64 bins of sqrt(r) (docs/fitters.md)
  radial_bins: 64
  wedge_restart_fraction: 0.02  # repeat an anisotropic fit from wedge starts when > 2 % stay rejected
  min_decay: 0                # keep a slowest term that decays little over the samples
  min_term_samples: 0         # keep a term visible at few samples (fast near-field terms)
detection:
  beam_sigma_px: 0            # the laser beam's sigma in px where known; 0: estimated from the sweep
  min_reflection_flux: 0      # spots with less of the beam's reflection are not the laser's; 0: estimated, -1: off
texture:
  min_noise_multiple: 10      # Eq. 6 uses medium intensities only
  max_saturation_fraction: 0.5
  min_radius_px: 2
pipeline:
  frames_in_flight: 8
  threads: 0                  # all cores
  commit_every: 64
