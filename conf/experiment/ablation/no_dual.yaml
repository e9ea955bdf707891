# @package _global_
# Ablation: single-frame predictor instead of the dual stream (Table II row 4).
model:
  memory_len: 2
  stpe: true
  dual_stream: false
