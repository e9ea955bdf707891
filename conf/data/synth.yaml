# The embedded synthetic default: `motp-data synth out=${paths.data}/synth` writes it. The fields, their
# defaults and what each means: the group's schema streammotp.data.config.DataConfig.
defaults:
  - schema
  - _self_
dataroot: ${paths.data}/synth
train_split: synth_train      # custom splits from <dataroot>/<version>/splits.json
val_split: synth_val          # what motp-eval and the demo's table report
tune_split: synth_tune        # validation during training, model selection, tracker tuning (never synth_val)
tracklets:
  seed: ${seed}
