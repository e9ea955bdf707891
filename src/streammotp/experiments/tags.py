"""MLflow tags of sweeps and sweep cells (the engine's tags are in ``streammotp.engine.mlflow_store``).

A sweep is one parent run (``streammotp.kind = sweep``) recording its name, scale and grid; each
cell (one point of the grid, one seed) is a child run (``kind = cell``, ``mlflow.parentRunId`` =
the sweep run) holding the swept settings as params, the evaluation metrics, and links to the
training and evaluation runs it made. The training and eval runs are re-parented under the cell.
"""

from streammotp.engine.mlflow_store import TAG_CHECKPOINT, TAG_KIND, TAG_SWEEP, TAG_TRAIN_RUN  # noqa: F401

PARENT = "mlflow.parentRunId"
KIND_SWEEP = "sweep"
KIND_CELL = "cell"
SWEEP_SCALE = "streammotp.sweep_scale"
SWEEP_ROWS = "streammotp.sweep_rows"
SWEEP_METRICS = "streammotp.sweep_metrics"
SWEEP_GRID = "streammotp.sweep_grid"
SWEEP_KEY = "streammotp.sweep_key"
CELL_HASH = "streammotp.cell_hash"
TRAIN_HASH = "streammotp.train_hash"
EVAL_RUN = "streammotp.eval_run_id"
STAGE = "streammotp.cell_stage"
