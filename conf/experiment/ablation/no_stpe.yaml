# @package _global_
# Ablation: no STPE: absolute coordinates as attributes (Table II row 3).
model:
  memory_len: 2
  stpe: false
  dual_stream: true
