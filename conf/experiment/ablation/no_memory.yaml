# @package _global_
# Ablation: no memory bank (Table II row 2).
model:
  memory_len: 0
  stpe: true
  dual_stream: true
