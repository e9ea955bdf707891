# @package _global_
# Table I row: StreamMOTP, Setting 1 (one-step MOTP: GT detections + GT past, 3 s).
defaults:
  - override /detector: gt
baseline: null
eval:
  setting: one_step
