# @package _global_
# Table I row: the Kalman baseline (no training), Setting 1.
defaults:
  - override /detector: gt
baseline: kalman
eval:
  setting: one_step
