"""Official-exact nuScenes tracking and prediction metrics (``motp-score``); numpy only, starts fast.

``score(dataroot, version, split, results, predictions=None, *, tp_recall=None, classes=None)``
returns the metric keys of docs/design.md; ``load_ground_truth`` reads a split's GT once for reuse.
"""

from streammotp.evaluation.api import load_ground_truth, score
from streammotp.evaluation.gt import DatarootError, GroundTruth
from streammotp.evaluation.splits import SplitError
from streammotp.evaluation.submission import SubmissionError

__all__ = ["score", "load_ground_truth", "GroundTruth", "SubmissionError", "SplitError", "DatarootError"]
