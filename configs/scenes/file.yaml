# A volume read from a .vdb (the `file` generator): data/small_veins.vdb, a coarse grid (0.4 mm
# voxels, 23 x 23 x 8) of the default scene's marble-like media with veins, written by
# Volume::Save (what `lucent synth` leaves in truth/volume.vdb). The path is relative to this
# file. 16 x 16 px of 0.2 mm. Like every grid it reaches 3 diffusion lengths of its media's
# longest-reaching channel (red, 0.97 mm) beyond the field on every side and as deep
# (synth/scene.h VolumeCoversItsLight reads the .vdb to check it): x and y [-3, 6.2) mm, 3.2 mm
# deep.
seed: 5
volume:
  generator: file
  path: data/small_veins.vdb
  eta: 1.3
transport:
  paths: 30000
laser:
  sigma_mm: 0.16      # 0.8 px: the reflection covers a few pixels
camera:
  photons_per_unit: 2.0e5
  read_noise: 5.0e-5
  saturation: 60000
  output: half
sweep:
  width_px: 16
  height_px: 16
  pixel_pitch_mm: 0.2
  jitter_px: 0.05
  heldout: 4
