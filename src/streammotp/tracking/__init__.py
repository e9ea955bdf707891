"""Online tracking + prediction over whole scenes (model and Kalman baseline), result files, scoring.

``evaluate_model(model, store, split, eval_cfg) -> dict[str, float]`` is the validation entry the
trainer calls; ``motp-eval`` (``streammotp.evaluate``) runs the same path on a checkpoint or
``baseline=kalman``. ``SceneReplayEnv`` / ``make_env`` replay a scene as a torchrl environment.
"""

from streammotp.tracking.evaluate import EvalConfig, evaluate_baseline, evaluate_model, evaluate_tracker
from streammotp.tracking.kalman import KalmanConfig, KalmanTracker
from streammotp.tracking.online import OnlineConfig, OnlineTracker

__all__ = ["EvalConfig", "evaluate_model", "evaluate_baseline", "evaluate_tracker", "KalmanConfig",
           "KalmanTracker", "OnlineConfig", "OnlineTracker"]
