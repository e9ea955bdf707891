# motp-eval: online tracking + prediction over whole scenes (streammotp.tracking). The fields, their
# defaults and what each means: the group's schema streammotp.tracking.config.EvalConfig (with the
# tracker's knobs of streammotp.tracking.config.OnlineConfig); `motp-eval --cfg job` prints every value.
defaults:
  - schema
  - kalman: synth        # the Kalman baseline's preset (conf/eval/kalman/: legacy | synth | nuscenes_mini)
  - _self_

split: ${data.val_split} # which scenes are run and scored
