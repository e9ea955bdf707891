# Root config of motp-train / motp-eval. Each group is a folder of conf/; `key=value` overrides any field.
defaults:
  - data: synth
  - detector: centerpoint
  - model: streammotp
  - train: default
  - eval: default
  - logger: mlflow
  - extensions: full     # full: every extension beyond the paper on | paper: StreamMOTP as printed
  - _self_
  - experiment: null
  - override hydra/launcher: basic

seed: 0
ckpt: null      # motp-eval: MLflow run id or checkpoint path
resume: null    # motp-train: MLflow run id or checkpoint path to continue
baseline: null  # motp-eval: `kalman` runs the non-learned baseline through the same path

paths:
  # Everything the framework writes by default lives under the project folder (absolute, so every
  # process of a sweep or of torchrun agrees). STREAMMOTP_HOME moves it.
  root: ${oc.env:STREAMMOTP_HOME,${hydra:runtime.cwd}}
  data: ${paths.root}/data
  runs: ${paths.root}/runs
  cache: ${paths.root}/.cache

hydra:
  run:
    dir: ${paths.runs}/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}   # microseconds: runs started together get their own
  sweep:
    dir: ${paths.root}/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}
    subdir: ${hydra.job.num}
