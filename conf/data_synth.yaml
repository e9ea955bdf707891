# App config of `motp-data synth out=DIR [overrides]` (also `python -m streammotp.world.cli`).
defaults:
  - synth: default
  - _self_

out: ???          # the dataroot to write
force: false      # overwrite a folder that already holds nuScenes tables or detection files
progress: true    # progress over scenes: a tqdm bar on a terminal, else plain lines:
progress_every: 8 # off a terminal, one line every N scenes (0 = none)
workers: 1        # processes simulating scenes in parallel (the output does not depend on it)
