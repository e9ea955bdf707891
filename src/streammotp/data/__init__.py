"""Data stage: nuScenes-format dataroot + detection JSON -> frame records (cached memmap TensorDict)
-> window batches ``[B, k]`` from a torchrl replay buffer. Keys and shapes: docs/KEYS.md.

Public entry points (imported lazily, so ``motp-data info`` starts without torch)::

    from streammotp.data import load_frames, load_frames_from_cfg, make_window_buffer, DataConfig, DataError
"""

from streammotp.lazy_exports import lazy_getattr

_EXPORTS = {
    "DataConfig": ".config", "DataError": ".errors", "FrameStore": ".store", "SceneInfo": ".store",
    "load_frames": ".store", "load_frames_from_cfg": ".store", "make_window_buffer": ".sampler",
    "WindowSampler": ".sampler", "read_dataroot": ".tables", "read_detections": ".detections",
}

__all__ = sorted(_EXPORTS)
__getattr__ = lazy_getattr(__name__, _EXPORTS)
