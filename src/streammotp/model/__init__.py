"""The StreamMOTP model (paper section III) as stateful TensorDict modules. See docs/KEYS.md, 'Model step'.
Imported lazily, so that the torch-free ``model.config`` loads without torch."""

from streammotp.lazy_exports import lazy_getattr

_EXPORTS = {
    "ModelConfig": ".config", "StreamMOTP": ".model", "StreamMOTPCore": ".model", "MemoryWriter": ".model",
    "build_model": ".model", "rollout": ".streaming", "window_loss": ".streaming", "frame_losses": ".losses",
    "gt_association": ".losses", "tracking_loss": ".losses", "prediction_loss": ".losses",
    "compute_anchors": ".anchors", "default_anchors": ".anchors", "load_or_compute_anchors": ".anchors",
    "agent_to_global": ".geometry", "global_to_agent": ".geometry",
}

__all__ = sorted(_EXPORTS)
__getattr__ = lazy_getattr(__name__, _EXPORTS)
