# @package _global_
# Ablation: no memory bank, no STPE, single-frame predictor (Table II row 1).
model:
  memory_len: 0
  stpe: false
  dual_stream: false
