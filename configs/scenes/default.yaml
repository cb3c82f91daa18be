# The built-in default scene of `lucent synth` and `lucent demo` (compiled in): a 12 x 12 px patch
# (0.25 mm pixels, 3 x 3 mm) of a marble-like material with darker veins along 30 degrees, lit at
# every pixel (144 spot frames and 4 held-out spots). Sized to simulate in about a minute on
# 2 cores with frames smooth enough to fit:
#   - the media are marble-like (sigma_s of Jensen's marble, no forward scattering) but absorb
#     about 30x more than marble, and the veins absorb more again and scatter less: marble's own
#     sigma_a (0.002-0.007 / mm) sends its light ~9 mm, far beyond a 3 mm field, in walks of
#     ~1000 events, most of them wasted; here the light decays over ~1 mm and a walk is ~20-40
#     events long, while the veins keep the highlight elongated (anisotropic);
#   - the next-event estimator (transport.estimator, the default) with 120,000 paths gives a
#     Monte Carlo noise of about 0.054 logE between two renders of one spot (0.038 per frame),
#     over the pixels above 3 noise floors (transport_benchmark scene_noise);
#   - the camera's read noise (2e-4, the noise floor in sweep.yaml) and shot noise (1e6 photons
#     per unit: 1-3 % where the glow is measured) are those of an HDR rig with a dynamic range
#     of ~100 above 3 floors around the spot;
#   - the first-surface reflection is the physical one (Fresnel at eta 1.3, camera.reflection_gain
#     1), fainter than the glow's peak, so spots locate to ~0.16 px here;
#   - the grid reaches 3 diffusion lengths beyond the field (synth/scene.h VolumeCoversItsLight).
seed: 1
volume:
  generator: veins
  medium: {sigma_s: [2.2, 2.6, 3.0], sigma_a: [0.15, 0.2, 0.3], g: 0.0}
  second_medium: {sigma_s: [0.8, 0.9, 1.0], sigma_a: [0.5, 0.6, 0.7], g: 0.0}
  eta: 1.3
  voxel_mm: 0.05
  origin_mm: [-3.0, -3.0]   # 3 diffusion lengths (red: 0.97 mm) around the field, as deep
  extent_mm: [9.0, 9.0, 3.0]
  veins: {angle_deg: 30, period_mm: 1.2, width: 0.3, turbulence: 0.5, noise_scale_mm: 1.0, stretch: 4}
laser:
  incidence_deg: 0
  sigma_mm: 0.2        # 0.8 px: the spot's reflection covers a few pixels
  power: 1.0
transport:
  estimator: next_event
  paths: 120000
camera:
  exposure: 1.0
  photons_per_unit: 1.0e6
  read_noise: 2.0e-4
  saturation: 60000
  output: half
sweep:
  width_px: 12
  height_px: 12
  pixel_pitch_mm: 0.25
  jitter_px: 0.05
  heldout: 4
truth:
  diffuse: true        # truth/diffuse.exr: the sum of the noise-free spot frames over every pixel
  paths: 1000000
