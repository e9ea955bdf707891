# @package _global_
# Table I row: StreamMOTP, Setting 2 (multi-step MOTP: Megvii detections, tracked histories, 6 s).
defaults:
  - override /detector: megvii
baseline: null
eval:
  setting: multi_step
