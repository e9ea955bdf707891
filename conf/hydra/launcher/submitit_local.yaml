# Local processes through submitit (hydra-submitit-launcher 1.2.0): the same job model as SLURM
# (one job per cell, pickled task, logs under .submitit/), on this machine. Useful to try a SLURM
# sweep locally. Logs through the sweep's local `mlflow server` like joblib.
#   make sweep SWEEP=memory_length ARGS="hydra/launcher=submitit_local"
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
timeout_min: 60
cpus_per_task: 1
gpus_per_node: 0
tasks_per_node: 1
mem_gb: 4
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
