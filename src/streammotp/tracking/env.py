"""A torchrl environment that replays one scene: one keyframe per step, for streaming users.

``SceneReplayEnv(frames)`` (frames: a scene's frame records, TensorDict ``[T]``, docs/KEYS.md) emits
frame t as the observation of step t (detections, ego pose, timestamp, ...). The action is
``("det", "id")``: the track id the policy gives each proposal. The step after the last frame is
``done``. Wrapped with ``InitTracker`` (``is_init`` at the scene start) and the policy's primers
(``TensorDictPrimer`` of the tracker bank and the model state), ``env.rollout(policy=...)`` runs the
scene online with all state carried in the TensorDict: without the primer torchrl drops the
``("next", ...)`` state silently (docs/design.md), which ``make_env`` guards against.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Composite, Unbounded
from torchrl.envs import EnvBase, InitTracker, TensorDictPrimer, TransformedEnv

OBS_SKIP = {"is_init", ("det", "id")}


def _spec_like(x: torch.Tensor):
    if x.dtype == torch.bool:
        return Binary(n=x.shape[-1] if x.ndim else 0, shape=x.shape, dtype=torch.bool)
    return Unbounded(shape=x.shape, dtype=x.dtype)


def spec_of(td: TensorDictBase) -> Composite:
    """An unbounded Composite spec with the shapes and dtypes of ``td`` (batch ``[]``)."""
    out = {}
    for k, v in td.items():
        if isinstance(v, TensorDictBase):
            out[k] = spec_of(v)
        elif isinstance(v, torch.Tensor):
            out[k] = _spec_like(v)
    return Composite(out, shape=())


class SceneReplayEnv(EnvBase):
    """Replays the keyframes of one scene in temporal order (batch size ``[]``)."""

    def __init__(self, frames: TensorDictBase):
        super().__init__(batch_size=torch.Size([]))
        order = torch.argsort(frames["frame_idx"], stable=True)
        self.frames = frames[order]
        first = self._obs(0)
        self.observation_spec = spec_of(first)
        n = first["det", "mask"].shape[-1]
        self.action_spec = Composite(det=Composite(id=Unbounded(shape=(n,), dtype=torch.int64)))
        self.reward_spec = Unbounded(shape=(1,))
        self.t = 0

    @property
    def num_frames(self) -> int:
        return int(self.frames.shape[0])

    def _obs(self, t: int) -> TensorDict:
        f = self.frames[t]
        td = f.exclude(*[k for k in OBS_SKIP if k in f.keys(True)])
        return td.clone()

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        self.t = 0
        td = self._obs(0)
        td.set("done", torch.zeros(1, dtype=torch.bool))
        td.set("terminated", torch.zeros(1, dtype=torch.bool))
        return td

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        self.t += 1
        done = self.t >= self.num_frames
        td = self._obs(min(self.t, self.num_frames - 1))
        td.set("reward", torch.zeros(1))
        td.set("done", torch.tensor([done]))
        td.set("terminated", torch.tensor([done]))
        return td

    def _set_seed(self, seed: int | None) -> None:
        return None


def make_env(frames: TensorDictBase, primers: Composite | dict | None) -> TransformedEnv:
    """``SceneReplayEnv`` + ``InitTracker`` + a primer of the policy's carried state.

    ``primers``: the Composite spec (or ``{key: spec}``) of every key the policy writes under
    ``"next"`` and reads back at the next step (tracker bank, model state). Refusing ``None`` keeps
    the state from being dropped without notice.
    """
    if not primers:
        raise ValueError("make_env needs the policy's state primers (e.g. policy.state_spec()); without them "
                         "torchrl drops the carried state silently")
    env = TransformedEnv(SceneReplayEnv(frames), InitTracker())
    spec = primers if isinstance(primers, Composite) else Composite(primers, shape=())
    env.append_transform(TensorDictPrimer(spec, expand_specs=True) if _has_expand() else TensorDictPrimer(spec))
    return env


def _has_expand() -> bool:
    import inspect

    return "expand_specs" in inspect.signature(TensorDictPrimer.__init__).parameters


class TrackerPolicy:
    """The online tracker (model step + track management) as a rollout policy.

    Reads the frame, ``is_init`` and the carried ``bank/*`` + ``state/*``; writes ``out/*``,
    ``("det", "id")`` (the action) and ``("next", "bank")``, ``("next", "state")``. ``state_spec()``
    is what ``make_env`` needs as primers.
    """

    def __init__(self, tracker, num_slots: int):
        from streammotp.tracking.online import OnlineTracker

        if not isinstance(tracker, OnlineTracker):
            raise TypeError("TrackerPolicy wraps a streammotp.tracking.online.OnlineTracker")
        self.tracker = tracker
        self.num_slots = num_slots

    def state_spec(self) -> Composite:
        from streammotp.model.memory import empty_state

        bank = self.tracker.new_bank()
        model_cfg = getattr(self.tracker.model.commit, "cfg", None)
        if model_cfg is None:
            raise TypeError("the tracker's model step has no cfg (needed to size state/*)")
        state = empty_state(1, self.num_slots, model_cfg)[0]
        return spec_of(TensorDict({"bank": bank, "state": state}, batch_size=[]))

    @torch.no_grad()
    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        init = bool(td["is_init"].reshape(-1)[0])
        bank = self.tracker.new_bank() if init else td["bank"]
        state = None if init else td["state"]
        frame = td.exclude("bank", "state", "next")
        new_bank, out, boxes = self.tracker.step(frame, bank, state)
        td.set(("det", "id"), out["det", "id"])
        td.set("out", out["out"])
        td.set(("next", "bank"), new_bank)
        td.set(("next", "state"), out["next", "state"])
        return td
