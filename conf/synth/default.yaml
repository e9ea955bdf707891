# motp-data synth: the synthetic driving town written as a nuScenes-format dataroot.
# Filled by the world package; see src/streammotp/world/.
