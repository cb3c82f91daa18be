# A volume read from a .vdb (the `file` generator): data/small_marble.vdb, a coarse (0.2 mm
# voxels, 16 x 16 x 8) marble with veins of skin1 written by Volume::Save (what `lucent synth`
# leaves in truth/volume.vdb). The path is relative to this file. 16 x 16 px of 0.2 mm. Its grid
# covers only the field (marble's light reaches 8.5 mm), so beyond it the outermost voxels
# repeat: a .vdb is taken as it is, not held to synth/scene.h's VolumeCoversItsLight.
seed: 5
volume:
  generator: file
  path: data/small_marble.vdb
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
