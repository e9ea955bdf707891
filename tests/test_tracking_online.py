"""The online tracker's track management (coasting through occlusion, births, deaths, unique ids) and
the torchrl replay environment, on the world's synthetic dataroot (`gt` detector).

The occlusion tests drive the tracker with a test-made *geometric* association step (nearest
same-class box within 2 m, constant-velocity futures in the agent frame) in place of a trained
model: a tiny model trained within this file's time budget does not associate yet, and what is
tested here is the tracker's bookkeeping around the step. The real model runs in the environment
test below and end to end in test_tracking_eval.py.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from streammotp.model import build_model
from streammotp.tracking.env import SceneReplayEnv, TrackerPolicy, make_env
from streammotp.tracking.config import EvalConfig, OnlineConfig
from streammotp.tracking.evaluate import make_model_tracker
from streammotp.tracking.online import ModelStep, OnlineTracker
from streammotp.tracking.runner import ModelSceneTracker
from tracking_fixtures import TINY, GeometricStep, synth_store


@pytest.fixture(scope="module")
def store(synth_dataroot, tmp_path_factory):
    return synth_store(synth_dataroot, "gt", cache=tmp_path_factory.mktemp("trk-cache"))


def _geometric_tracker(store, max_age: int) -> ModelSceneTracker:
    step = GeometricStep()
    ms = ModelStep(step.associate, step.commit, history_len=4, num_modes=2, future_len=12)
    return ModelSceneTracker(OnlineTracker(ms, OnlineConfig(match_prob=0.5, birth_score=0.1, max_age=max_age),
                                           capacity=store.max_objects))


def _moving_instance(frames, span: int = 11) -> tuple[int, int]:
    """(GT instance, first frame) of an object detected in ``span`` consecutive frames that moves
    > 1.5 m per frame there (so a 3-frame gap is far beyond the 2 m association gate), along a nearly
    straight line at a nearly constant speed (so the test step's constant-velocity coasting can follow)."""
    inst = frames["det", "gt_inst"].numpy()
    xyz = frames["det", "xyz"].numpy()
    for first in range(0, frames.shape[0] - span):
        common = set(inst[first][inst[first] >= 0])
        for t in range(first, first + span):
            common &= set(inst[t][inst[t] >= 0])
        for i in sorted(common):
            path = np.stack([xyz[t][inst[t] == i][0, :2] for t in range(first, first + span)])
            p0, p1 = path[0], path[-1]
            straight = p0 + np.linspace(0.0, 1.0, span)[:, None] * (p1 - p0)
            # fast, and close to constant velocity: the test is about bookkeeping, not motion models
            if np.linalg.norm(p1 - p0) > 1.5 * (span - 1) and np.abs(path - straight).max() < 0.5:
                return int(i), first
    raise AssertionError("the synthetic scene has no fast object detected through 11 frames")


def _ids_of(tracker, frames, inst: int, hidden: range) -> dict[int, int]:
    tracker.reset()
    ids = {}
    for t in range(frames.shape[0]):
        f = frames[t].clone()
        hit = f["det", "gt_inst"] == inst
        if t in hidden:
            f.set(("det", "mask"), f["det", "mask"] & ~hit)
        boxes = tracker.step(f)
        assert len(set(boxes.track_id.tolist())) == len(boxes), "an id appears twice in one frame"
        if t not in hidden and hit.any():
            slot = int(torch.nonzero(hit)[0])
            k = np.nonzero(boxes.slot == slot)[0]
            if k.size:
                ids[t] = int(boxes.track_id[k[0]])
    return ids


def test_ids_survive_an_occlusion_only_with_coasting(store):
    found = None
    for sid in store.split_scene_ids("synth_val") + store.split_scene_ids("synth_train"):
        try:
            found = (store.scene_frames(sid), *_moving_instance(store.scene_frames(sid)))
            break
        except AssertionError:
            continue
    assert found is not None, "no synthetic scene has a fast object detected through 11 frames"
    frames, inst, f = found
    hidden = range(f + 3, f + 6)  # 3 frames without its detection: it moves > 4.5 m meanwhile
    kept = _ids_of(_geometric_tracker(store, max_age=3), frames, inst, hidden)
    assert kept[f + 2] == kept[f + 6] == kept[f + 10]
    lost = _ids_of(_geometric_tracker(store, max_age=0), frames, inst, hidden)
    assert lost[f + 2] != lost[f + 6]


def test_lost_tracks_die_after_max_age(store):
    sid = store.split_scene_ids("synth_val")[0]
    frames = store.scene_frames(sid)
    trk = _geometric_tracker(store, max_age=2)
    trk.reset()
    trk.step(frames[0])
    alive0 = trk.bank["mask"].sum()
    assert alive0 == frames[0]["det", "mask"].sum()
    empty = frames[1].clone()
    empty.set(("det", "mask"), torch.zeros_like(empty["det", "mask"]))
    for age in (1, 2):
        trk.step(empty)
        assert trk.bank["mask"].sum() == alive0 and (trk.bank["age"][trk.bank["mask"]] == age).all()
    trk.step(empty)
    assert trk.bank["mask"].sum() == 0


def test_env_rollout_equals_the_plain_loop(store):
    """The real (untrained, seeded) model through env.rollout gives the same ids and plans as the loop."""
    torch.manual_seed(0)
    model = build_model(TINY).eval()
    frames = store.scene_frames(store.split_scene_ids("synth_val")[0])[:8]
    cfg = EvalConfig(birth_score=0.1)
    loop = make_model_tracker(model, store, cfg)
    loop_ids, loop_plans = [], []
    loop.reset()
    for t in range(frames.shape[0]):
        boxes = loop.step(frames[t])
        ids = torch.full((store.max_objects,), -1, dtype=torch.int64)
        ids[torch.as_tensor(boxes.slot)] = torch.as_tensor(boxes.track_id)
        loop_ids.append(ids)
    policy = TrackerPolicy(make_model_tracker(model, store, cfg).tracker, store.max_objects)
    env = make_env(frames, policy.state_spec())
    roll = env.rollout(max_steps=100, policy=policy)
    assert roll.shape[0] == frames.shape[0]
    assert roll["is_init"].view(-1).tolist() == [True] + [False] * (frames.shape[0] - 1)
    assert torch.equal(roll["det", "id"], torch.stack(loop_ids))
    # the memory bank really travelled: later frames see written memory
    assert roll["state", "mem_mask"][-1].any()


def test_env_refuses_to_run_without_state_primers(store):
    frames = store.scene_frames(store.split_scene_ids("synth_val")[0])[:3]
    with pytest.raises(ValueError, match="primers"):
        make_env(frames, None)
    env = SceneReplayEnv(frames)
    td = env.reset()
    assert torch.equal(td["det", "xyz"], frames[0]["det", "xyz"])


def test_greedy_above_is_descending_one_to_one_with_flat_order_ties():
    """greedy_above == the rule it documents, taken literally: visit every entry by descending score
    (ties in row-major order), keep it when >= threshold and its row and column are unused."""
    from streammotp.tracking.association import greedy_above

    rng = np.random.default_rng(0)
    for i in range(200):
        n, m = (int(v) for v in rng.integers(1, 25, 2))
        score = rng.random((n, m))
        score[rng.random((n, m)) < 0.3] = -1.0
        if i % 2:
            score = np.round(score, 1)  # many ties
        entries = sorted(((-score[r, c], r * m + c) for r in range(n) for c in range(m)))
        used_r, used_c, want = set(), set(), []
        for neg, f in entries:
            r, c = divmod(f, m)
            if -neg >= 0.2 and r not in used_r and c not in used_c:
                used_r.add(r)
                used_c.add(c)
                want.append((r, c))
        rows, cols = greedy_above(score, 0.2)
        assert list(zip(rows.tolist(), cols.tolist())) == want
