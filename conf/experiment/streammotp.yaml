# @package _global_
# The full StreamMOTP model (memory bank + STPE + dual-stream predictor), as conf/model/streammotp.yaml.
# A row of Table I (`sweeps/overall.yaml`); it changes nothing, so it names the default.
baseline: null
