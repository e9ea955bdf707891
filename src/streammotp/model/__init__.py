"""The StreamMOTP model (paper section III) as stateful TensorDict modules. See docs/KEYS.md, 'Model step'."""

from .anchors import compute_anchors, default_anchors, load_or_compute_anchors
from .config import ModelConfig
from .geometry import agent_to_global, global_to_agent
from .losses import frame_losses, gt_association, prediction_loss, tracking_loss
from .model import MemoryWriter, StreamMOTP, StreamMOTPCore, build_model
from .streaming import rollout, window_loss

__all__ = [
    "ModelConfig", "StreamMOTP", "StreamMOTPCore", "MemoryWriter", "build_model", "rollout", "window_loss",
    "frame_losses", "gt_association", "tracking_loss", "prediction_loss", "compute_anchors",
    "default_anchors", "load_or_compute_anchors", "agent_to_global", "global_to_agent",
]
