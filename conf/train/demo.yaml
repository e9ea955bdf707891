# `make demo`: the small default trained on 2 CPU cores within a few minutes: a fixed budget of 3 epochs
# (342 optimizer steps on the default dataset); max_minutes is a safety cap only (a run that hits it ends
# `time_limit`, and the demo says its result does not count).
defaults:
  - default
  - _self_
name: demo
epochs: 3
lr: 1.5e-3               # chosen on synth_tune (docs/prediction.md, "The demo's learning rate")
max_minutes: 15          # safety cap; the budget is the 3 epochs
val_every: 100           # validate once, at the end (the online evaluation of whole data.tune_split scenes)
best_metric: amota       # best.pt by the tune split's AMOTA
best_mode: max
val_max_windows: 32
memory_sampling:
  start_epoch: 0.25
  ramp_epochs: 1
log_every: 20
progress_every: 25        # off a terminal: 4 step lines per epoch of 114
