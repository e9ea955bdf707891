"""Training engine: ``motp-train``'s loop and the pieces other tools reuse.

- ``mlflow_store``: tracking URI (embedded sqlite default / ``MLFLOW_TRACKING_URI``), fail-fast check,
  params/tags, ``RunLogger`` with a heartbeat (``motp-eval`` and ``motp-runs`` import it).
- ``checkpoint``: atomic, digest-checked checkpoints, ``last``/``last.prev``/``best``, ``resolve_checkpoint``
  for ``resume=`` / ``ckpt=`` (a file, a run folder or an MLflow run id).
- ``trainer``: ``Trainer`` (streaming windows, AdamW + schedule, clipping, AMP, stop/resume, DDP).
- ``objective``: one window = one forward (``train.memory_warmup``); ``schedule``: LR and the memory
  bank's scheduled sampling; ``components``: data + model wiring; ``distributed``, ``signals``, ``batches``.
"""
