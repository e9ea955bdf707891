# No tracking (quick local debugging). Checkpoints and logs still go to the run folder.
defaults:
  - schema
  - _self_
enabled: false
log_checkpoints: false
