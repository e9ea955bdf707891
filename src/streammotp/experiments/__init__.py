"""Sweeps and experiment history.

- ``sweep``: ``make sweep SWEEP=<name>``: one sweep file of ``sweeps/`` as a Hydra multirun of cells,
  recorded as a parent MLflow run with one child run per cell; table + plot at the end.
- ``cell``: the Hydra app of one cell (train, evaluate, skip/resume by config hash).
- ``runs_cli``: ``motp-runs``, listing/filtering runs, paper-style tables, the best run.
- ``spec`` (sweep files), ``history`` (runs with an honest status), ``tables``, ``plots``,
  ``cellkey``, ``tags``, ``mlflow_server``.
"""
