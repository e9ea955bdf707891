# motp-train (streammotp.engine.trainer.TrainConfig). Small by default so `make demo` trains on 2 CPU
# cores in minutes; conf/train/paper.yaml holds the paper's schedule (180 epochs, sampling from 30).
name: default
epochs: 12
batch_size: 4            # B windows of data.slice_len frames per optimizer step (per rank under DDP)
lr: 5.0e-4
weight_decay: 0.01
betas: [0.9, 0.999]
grad_clip: 5.0           # max global grad norm; null = off
lr_schedule:
  name: cosine           # cosine | constant
  warmup_steps: 20
  min_ratio: 0.05
memory_sampling:         # scheduled sampling of the memory bank (paper 'Training'; engine/schedule.py)
  enabled: true
  start_epoch: 2         # keep-probability p_min until here, then a sigmoid rise ...
  ramp_epochs: 6         # ... reaching 1 after this many epochs
  steepness: 10.0
  p_min: 0.0
own_assoc:               # extension (extensions=full turns it on): rows trained on the model's own association
  enabled: false         # (tracklets + memory ids from its previous frame's plan; model/self_tracking.py) ...
  start_epoch: 1.0       # ... with a probability rising on a sigmoid from 0 here ...
  ramp_epochs: 2.0
  steepness: 10.0
  p_max: 0.5             # ... to this
  birth_score: 0.3       # its births and lost tracks
  max_age: 3
# Memory before a window's first frame: none (paper: each training slice starts empty, which keeps
# the slice x memory comparison meaningful) | burn_in (extension: run the model without gradients
# over the burn_in_frames preceding frames of the scene first).
memory_warmup: none
burn_in_frames: 4
device: auto             # auto | cpu | cuda
amp: auto                # auto = on with CUDA (bf16 when supported, else fp16 + GradScaler) | true | false
threads: 1               # CPU threads per process (0 = torch default). 1: these small tensors gain little
                         # from intra-op threads, and on busy cores OpenMP threads spin-wait
deterministic: true      # torch.use_deterministic_algorithms (CPU runs are bit-reproducible)
max_minutes: null        # wall-clock budget; when spent: checkpoint, final validation, run ends FINISHED
val_every: 1             # validate every N epochs (and after the last one)
val_max_windows: null    # cap on validation windows (null = all)
online_eval: auto        # auto: also run streammotp.tracking's whole-scene evaluation when it exists | false
best_metric: val_loss    # metric that selects best.pt ...
best_mode: min           # ... lower (min) or higher (max) is better
steps_per_epoch: null    # cap on optimizer steps per epoch (smoke tests); null = every window once
progress: true           # progress on rank 0: tqdm bars (epochs, steps) on a terminal, else step lines:
progress_every: 10       # off a terminal (logs, pipes, sweeps) one log line every N steps of an epoch (0 = none)
log_every: 10            # step-level MLflow metrics every N optimizer steps (0 = off)
anchor_endpoints: 20000  # at most this many training future endpoints for the k-means anchors
init_from: null          # fine-tuning: a checkpoint (file | run folder | MLflow run id) whose model weights start a
                         # NEW run (optimizer, step, sampler, MLflow run are this run's); the model config must match
