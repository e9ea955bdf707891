# The wider and deeper StreamMOTP (`model=streammotp_deep`, the default before 2026-12-13): D = 128, twice the
# heads and neighbours and a second decoder layer over conf/model/streammotp.yaml; for GPU training. About 2x
# the default's online step on CPU (bench/bench_model.py --widths); the 3-epoch A/B is in README "Model sizes".
defaults:
  - streammotp
  - _self_
name: streammotp_deep
dim: 128
heads: 8
neighbours: 16
pred_layers: 2
