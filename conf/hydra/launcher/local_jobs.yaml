# Local processes through hydra-submitit-launcher 1.2.0 (`submitit_local`), extended: the same job
# (one job per cell, pickled task, logs under .submitit/), on this machine. Useful to try a SLURM
# sweep locally. Logs through the sweep's local `mlflow server` like joblib.
#   make sweep SWEEP=memory_length ARGS="hydra/launcher=local_jobs"
defaults:
  - submitit_local   # the plugin's structured config (schema: typos fail)
  - _self_
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
timeout_min: 60
cpus_per_task: 1
gpus_per_node: 0
tasks_per_node: 1
mem_gb: 4
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
