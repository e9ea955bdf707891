# @package _global_
# Table I row: the Kalman baseline (no training), Setting 2.
defaults:
  - override /detector: megvii
baseline: kalman
eval:
  setting: multi_step
