# No tracking (quick local debugging). Checkpoints and logs still go to the run folder.
enabled: false
tracking_uri: null
experiment: streammotp
run_name: null
run_label: null
sweep: null
heartbeat_s: 30
connect_timeout_s: 5
log_checkpoints: false
