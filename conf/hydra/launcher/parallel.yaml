# Parallel local processes: hydra-joblib-launcher 1.2.0 (loky backend), extended. n_jobs cells at once.
# The sweep command starts an `mlflow server` on 127.0.0.1 for the sweep (unless MLFLOW_TRACKING_URI
# is set) so that the processes never write one sqlite file at once.
#   make sweep SWEEP=slice_memory ARGS="hydra/launcher=parallel hydra.launcher.n_jobs=2"
# Each cell trains with torch threads = OMP_NUM_THREADS (set it to cores / n_jobs).
defaults:
  - joblib   # the plugin's structured config (schema: typos fail)
  - _self_
n_jobs: 2
backend: null
prefer: processes
require: null
verbose: 0
timeout: null
pre_dispatch: 2*n_jobs
batch_size: auto
temp_folder: null
max_nbytes: null
mmap_mode: r
