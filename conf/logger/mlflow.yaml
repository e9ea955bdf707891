# MLflow tracking (streammotp.engine.mlflow_store). MLFLOW_TRACKING_URI, when set, wins over tracking_uri.
enabled: true
# null = embedded store: sqlite at ${paths.root}/mlflow.db + artifacts in ${paths.root}/mlartifacts.
tracking_uri: null
experiment: streammotp
run_name: null        # null = built from what differs (engine/run_identity.py): kind, method, dataset/split,
                      # detector, setting, the overrides
run_label: null       # put in front of the built name (sweep cells: cell-<hash>)
sweep: null           # recorded as tag streammotp.sweep (set by sweep commands)
heartbeat_s: 30       # tag streammotp.heartbeat refresh period, <= 60
connect_timeout_s: 5  # reachability check at start
log_checkpoints: true # copy best/last checkpoints into the run's artifacts at the end
