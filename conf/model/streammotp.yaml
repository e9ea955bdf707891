# StreamMOTP (paper section III). The fields, their defaults and what each means: the group's schema
# streammotp.model.config.ModelConfig (`motp-train --cfg job` prints every value); this option keeps them
# and ties the lengths to the data's. model=streammotp_deep is the wider, deeper one.
defaults:
  - schema
  - _self_
history_len: ${oc.select:data.history_len,4}   # Th
future_len: ${oc.select:data.future_len,12}    # Tf (tracklet branch predicts Tf+1)
