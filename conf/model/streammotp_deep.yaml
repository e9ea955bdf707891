# The wider and deeper StreamMOTP (`model=streammotp_deep`): D = 128, twice the heads and neighbours and a
# second decoder layer over model=streammotp; for GPU training. Its cost and the A/B against the
# default: README "Model sizes" (python -m bench bench_model --widths measures it here).
defaults:
  - streammotp
  - _self_
name: streammotp_deep
dim: 128
heads: 8
neighbours: 16
pred_layers: 2
