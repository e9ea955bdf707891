"""A warning for tracking results that score but say nothing: every track one frame long (nothing
was associated from frame to frame) or AMOTA 0. An under-trained model at a tiny sweep scale gives
exactly that, and a table of such rows reads like a result."""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Mapping

from streammotp.evaluation.submission import SampleBoxes

log = logging.getLogger(__name__)


def degenerate_reason(boxes: Mapping[str, SampleBoxes], metrics: Mapping[str, float]) -> str | None:
    """Why these tracking results are degenerate, or None when they are not."""
    lengths = Counter(tid for sample in boxes.values() for tid in sample.track_id)
    amota = metrics.get("amota")
    if lengths and max(lengths.values()) == 1:
        scored = "" if amota is None else f" (AMOTA {amota:.3f})"
        return (f"every one of its {len(lengths)} tracks is one frame long{scored}: nothing was associated from "
                f"frame to frame")
    if amota == 0.0:
        return f"AMOTA is 0 ({sum(lengths.values())} boxes in {len(lengths)} tracks)"
    return None


def warn_if_degenerate(boxes: Mapping[str, SampleBoxes], metrics: Mapping[str, float], source: str) -> None:
    reason = degenerate_reason(boxes, metrics)
    if reason:
        log.warning("tracking results %s are degenerate: %s; train longer (more steps) or check the tracker's "
                    "settings before reading these metrics", source, reason)
