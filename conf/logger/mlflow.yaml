# MLflow tracking (streammotp.engine.mlflow_store). The fields, their defaults and what each means: the
# group's schema streammotp.engine.config.LoggerConfig; MLFLOW_TRACKING_URI, when set, wins over tracking_uri.
defaults:
  - schema
  - _self_
