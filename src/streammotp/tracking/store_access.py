"""What the tracker needs from a ``streammotp.data.FrameStore``: scenes of a split, sample tokens."""

from __future__ import annotations

from tensordict import TensorDict


def split_scenes(store, split: str) -> list[int]:
    """Scene ids of ``split`` in the store's order."""
    return store.split_scene_ids(split)


def scene_key(scene: int) -> str:
    """Prefix that makes tracking ids unique per scene in the submission."""
    return f"s{int(scene)}"


def sample_token_of(store, frame: TensorDict) -> str:
    return store.index["samples"][int(frame["sample_idx"])]


def split_sample_tokens(store, split: str) -> list[str]:
    return [t for s in store.split_scene_ids(split) for t in store.sample_tokens(s)]
