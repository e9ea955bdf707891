# The wider and deeper StreamMOTP (`model=streammotp_deep`): twice the heads and neighbours and a second
# decoder layer over conf/model/streammotp.yaml; for GPU training. About 1.7x the default's online step on CPU
# (bench/bench_model.py --widths) at the same tracking and prediction quality in a 3-epoch A/B (README).
defaults:
  - streammotp
  - _self_
name: streammotp_deep
heads: 8
neighbours: 16
pred_layers: 2
