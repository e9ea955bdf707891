# SLURM through hydra-submitit-launcher 1.2.0 (`submitit_slurm`), extended: one job per sweep cell; DDP inside the job
# (the cell runs `python -m streammotp.engine.spawn <sweep.nproc>` for training when
# sweep.nproc > 1: ranks on the job's node, no port beyond loopback). Preemption/timeout: submitit sends SIGUSR2/SIGTERM `signal_delay_s` before the end,
# the trainer checkpoints and ends its MLflow run resumable, and the requeued job (max_num_timeout
# requeues) or a re-run of the sweep resumes the cell from its checkpoint (cells are keyed by the
# hash of their resolved config). Compute nodes cannot reach a 127.0.0.1 server: set
# MLFLOW_TRACKING_URI to a shared `mlflow server` before sweeping.
#   MLFLOW_TRACKING_URI=http://mlflow-host:5000 make sweep SWEEP=ablation \
#     ARGS="sweep.scale=paper sweep.nproc=4 hydra/launcher=slurm hydra.launcher.partition=gpu"
defaults:
  - submitit_slurm   # the plugin's structured config (schema: typos fail)
  - _self_
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
timeout_min: 1440
cpus_per_task: 8
gpus_per_node: 4
tasks_per_node: 1
mem_gb: 64
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
partition: null
qos: null
comment: null
constraint: null
exclude: null
gres: null
cpus_per_gpu: null
gpus_per_task: null
mem_per_gpu: null
mem_per_cpu: null
account: null
signal_delay_s: 120
max_num_timeout: 3
additional_parameters: {}
array_parallelism: 64
setup: null
