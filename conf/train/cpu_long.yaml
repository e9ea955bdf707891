# A longer CPU run with a fixed step budget (8 epochs of every training window: 1824 optimizer steps on the
# default synthetic dataset's 24 train scenes), so results do not depend on the machine's speed. 8 epochs, not
# the earlier 3 (684 steps): in the 8-epoch runs (seeds 0-2) synth_tune's val_loss is still falling after epoch
# 3 (42-50 there, 36 at epoch 8), and so is minADE_k6_3s (0.63-0.77 to 0.56); synth_val: README, "Results on CPU
# budgets". 45-55 min of one core on this project's 2-core VM with two runs side by side. max_minutes is only a
# safety cap: a run that hits it ends `time_limit` and does not count as a cpu_long result. best.pt stays the
# default's: by val_loss, the training objective (tracking and prediction) on data.tune_split (an AMOTA choice
# kept the first epoch, whose predictor is the least trained).
defaults:
  - default
  - _self_
name: cpu_long
epochs: 8
lr: 1.0e-3
max_minutes: 150
val_max_windows: 64
lr_schedule:
  warmup_steps: 50
memory_sampling:
  start_epoch: 0.5
  ramp_epochs: 1.5
log_every: 20
