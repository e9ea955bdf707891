# @package _global_
# Ablation: the full model (Table II row 5).
model:
  memory_len: 2
  stpe: true
  dual_stream: true
