# motp-train's schedule. The fields, their defaults and what each means: the group's schema
# streammotp.engine.config.TrainConfig (`motp-train --cfg job` prints every value). Small by default so
# `make demo` trains on 2 CPU cores in minutes; train=paper holds the paper's schedule.
defaults:
  - schema
  - _self_
