# What `lucent fit` does on a mesh sweep (docs/mesh.md) without --config, spelled out: the
# paper's Section 5 model, Eq. 9 (isotropic, one fall-off for all channels, n = 3), the same
# with a fall-off per channel, the tangent-frame 8-segment variant and the dipole baseline; the
# other keys as configs/fit/default.
variants: [iso_shared, iso_channel, seg8_shared, dipole_jensen]
binning:
  noise_threshold: 3          # 3 noise floors: a mesh has no reach test to end a dim channel's
                              # samples, so a lower threshold would pass vertices of pure noise
fitting:
  max_terms: 3                # n of Eq. 9, reduced where a fit is unstable
texture:
  min_radius_px: 2            # on a mesh: mean edge lengths
mesh:
  max_falloff_edges: 4        # a fall-off faster than 4 / (mean edge) is unresolvable: unstable
  max_log_error: 1.0          # a fit worse than this over its own samples is unstable
