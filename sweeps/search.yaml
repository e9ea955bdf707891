# Hyper-parameter search over the model's main knobs with hydra-optuna-sweeper 1.3.0 (TPE, seeded).
# The study is in memory (a sqlite study storage fails under SQLAlchemy 2 with optuna 2.10): a
# killed search re-run starts a new study (same sweep run in MLflow; trials with an identical
# config are skipped by their hash, others are sampled afresh). Its best trial, with its checkpoint:
#   motp-runs --sweep search --best amota
#   make sweep SWEEP=search ARGS="sweep.scale=small"
name: search
table: "Optuna search: AMOTA over width, depth, memory length, learning rate, tracking-loss weight"
rows: [model.dim, model.num_layers, model.memory_len, train.lr, model.track_loss_weight]
metrics: [amota, mota, minade_k6_3s, minfde_k6_3s]
search:
  objective: amota
  direction: maximize
  n_trials: 12
  n_jobs: 1
  sampler_seed: 0
  params:
    model.dim: choice(32, 64, 128)
    model.num_layers: choice(1, 2)
    model.memory_len: choice(0, 1, 2, 3)
    train.lr: tag(log, interval(1e-4, 2e-3))
    model.track_loss_weight: tag(log, interval(5.0, 100.0))
overrides: [detector=centerpoint, eval.setting=multi_step, eval.tp_recall=0.6]
scales:
  small:
    base: small            # sweeps/scales/small.yaml, less the searched keys (model.dim, model.num_layers, ...)
    description: "4 Optuna trials (the searched keys are the search's, not the base's)"
    overrides: ["hydra.sweeper.n_trials=4"]
    minutes_per_cell: 6    # wall per trial, one at a time on 2 CPU cores (3.0-3.7 min at dim 64, 6.0-6.1 at dim 128 with 2 layers)
  paper:
    description: "real nuScenes trainval, 48 trials of 60 epochs each (train=paper train.epochs=60), one GPU per trial; use n_jobs with a launcher for parallel trials"
    seeds: [0]
    overrides: [data=nuscenes, train=paper, train.epochs=60, "hydra.sweeper.n_trials=48"]
