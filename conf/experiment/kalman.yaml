# @package _global_
# The non-learned Kalman baseline (AB3DMOT style, CV/CTRV modes): no training, evaluated by
# `motp-eval baseline=kalman` through the same path and metrics. A row of Table I.
baseline: kalman
