"""Online tracking + prediction over whole scenes (model and Kalman baseline), result files, scoring.

``evaluate_model(model, store, split, eval_cfg) -> dict[str, float]`` is the validation entry the
trainer calls; ``motp-eval`` (``streammotp.evaluate``) runs the same path on a checkpoint or
``baseline=kalman``. ``SceneReplayEnv`` / ``make_env`` replay a scene as a torchrl environment.
Imported lazily, so that the torch-free ``tracking.config`` loads without torch.
"""

from streammotp.lazy_exports import lazy_getattr

_EXPORTS = {
    "EvalConfig": ".config", "OnlineConfig": ".config", "evaluate_model": ".evaluate", "evaluate_baseline": ".evaluate",
    "evaluate_tracker": ".evaluate", "KalmanConfig": ".config", "KalmanTracker": ".kalman", "OnlineTracker": ".online",
}

__all__ = sorted(_EXPORTS)
__getattr__ = lazy_getattr(__name__, _EXPORTS)
