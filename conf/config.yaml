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

# The sweep a cell belongs to, set by motp-sweep on every cell's command line (so it crosses every
# launcher); null outside a sweep. How a cell runs, not what it computes: left out of the cell hash
# (experiments/cellkey.py), of run params and of run names.
sweep:
  name: null       # the sweep file's name (tag streammotp.sweep)
  run: null        # MLflow run id of the sweep's parent run
  nproc: 1         # DDP processes per cell (engine/spawn.py)
  objective: null  # the metric a cell returns to an Optuna sweeper
  swept: []        # the keys the sweep varies: a cell's label shows these overrides only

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
