"""Track management around the plan (streammotp.tracking.management and the online tracker's use of it):
the dustbin rule of the assignment, gating, the geometric second stage, tentative tracks, birth
suppression, and coasting that keeps a lost track's observed box, yaw and history.

The tracker is driven by hand-made frames and a scripted association step (test double of the model's
outputs, as in test_tracking_online.py): what is tested is the bookkeeping around a given plan.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from streammotp.tracking.config import OnlineConfig
from streammotp.tracking.management import centre_gate, dustbin_assignment, gated_nearest, occupied
from streammotp.tracking.online import ModelStep, OnlineTracker
from tracking_fixtures import GeometricStep

N = 6
GATES = {"car": 2.0, "truck": 2.5, "bus": 3.0, "trailer": 3.0, "motorcycle": 2.0, "bicycle": 1.5, "pedestrian": 1.0}


def _plan(p: np.ndarray) -> np.ndarray:
    """A plan [M+1, N+1] from the real block and dustbins given as the last row/column of ``p``."""
    return np.asarray(p, dtype=np.float64)


def test_a_pair_never_wins_against_its_dustbins():
    plan = _plan([[0.45, 0.05, 0.50],    # tracklet 0: its dustbin (0.50) beats its best pair
                  [0.10, 0.80, 0.10],
                  [0.45, 0.15, 0.0]])    # proposal 0: dustbin 0.45, proposal 1: 0.15
    ok = np.ones((2, 2), bool)
    rows, cols = dustbin_assignment(plan, ok, 0.0)
    assert list(zip(rows.tolist(), cols.tolist())) == [(1, 1)]
    plan[0] = [0.55, 0.05, 0.40]  # now the pair beats both dustbins (0.40 and 0.45)
    rows, cols = dustbin_assignment(plan, ok, 0.0)
    assert list(zip(rows.tolist(), cols.tolist())) == [(0, 0), (1, 1)]
    # the probability threshold and the allowed mask still apply
    assert dustbin_assignment(plan, ok, 0.6)[0].tolist() == [1]
    assert dustbin_assignment(plan, np.array([[False, True], [True, True]]), 0.0)[0].tolist() == [1]


def test_dustbin_assignment_is_the_frame_optimum_not_greedy():
    # greedy would take (0, 0) = 0.6 first and leave tracklet 1 unmatched; the likelihood of the frame
    # prefers (0, 1) and (1, 0).
    plan = _plan([[0.60, 0.39, 0.01],
                  [0.58, 0.01, 0.41],
                  [0.01, 0.01, 0.0]])
    rows, cols = dustbin_assignment(plan, np.ones((2, 2), bool), 0.0)
    assert sorted(zip(rows.tolist(), cols.tolist())) == [(0, 1), (1, 0)]
    # brute force over every one-to-one choice, each unmatched side paying its dustbin
    best, best_cost = None, math.inf
    for a in (None, 0, 1):
        for b in (None, 0, 1):
            if a is not None and a == b:
                continue
            cost = -(math.log(plan[0, a]) if a is not None else math.log(plan[0, 2]))
            cost -= math.log(plan[1, b]) if b is not None else math.log(plan[1, 2])
            for j in (0, 1):
                if j not in (a, b):
                    cost -= math.log(plan[2, j])
            if cost < best_cost:
                best, best_cost = (a, b), cost
    assert best == (1, 0)


def test_gate_and_second_stage_and_occupancy():
    trk = np.array([[0.0, 0.0], [10.0, 0.0]])
    det = np.array([[1.5, 0.0], [10.2, 0.0], [30.0, 0.0]])
    g = centre_gate(trk, det, np.array([2.0, 1.0]))
    assert g.tolist() == [[True, False, False], [False, True, False]]
    rows, cols = gated_nearest(trk, det, np.array([0, 0]), np.array([0, 0, 0]), np.array([1.0, 1.0]))
    assert list(zip(rows.tolist(), cols.tolist())) == [(1, 1)]  # 1.5 m is outside track 0's 1 m gate
    rows, cols = gated_nearest(trk, det, np.array([0, 0]), np.array([6, 0, 0]), np.array([2.0, 1.0]))
    assert list(zip(rows.tolist(), cols.tolist())) == [(1, 1)]  # another class never matches
    busy = occupied(det, np.array([0, 0, 0]), trk, np.array([0, 0]), np.array([2.0, 2.0, 2.0]))
    assert busy.tolist() == [True, True, False]


def _frame(t: int, boxes: list[tuple], n: int = N) -> TensorDict:
    """A frame record with ``boxes`` = (x, y, yaw, vx, vy, cls, score) in slot order."""
    det = {"mask": torch.zeros(n, dtype=torch.bool), "xyz": torch.zeros(n, 3, dtype=torch.float64),
           "wlh": torch.tensor([[1.9, 4.6, 1.7]] * n), "yaw": torch.zeros(n, dtype=torch.float64),
           "vel": torch.zeros(n, 2), "cls": torch.zeros(n, dtype=torch.int64), "score": torch.zeros(n),
           "gt_inst": torch.full((n,), -1, dtype=torch.int64)}
    for s, (x, y, yaw, vx, vy, c, score) in enumerate(boxes):
        det["mask"][s] = True
        det["xyz"][s, :2] = torch.tensor([x, y], dtype=torch.float64)
        det["yaw"][s], det["cls"][s], det["score"][s] = yaw, c, score
        det["vel"][s] = torch.tensor([vx, vy])
    return TensorDict({"det": det, "timestamp": torch.tensor(0.5 * t, dtype=torch.float64),
                       "ego": torch.zeros(3, dtype=torch.float64), "frame_idx": torch.tensor(t),
                       "is_init": torch.tensor([t == 0])}, batch_size=[])


class ScriptedPlan(GeometricStep):
    """The geometric step, with the plan of chosen frames replaced by ``plans[t]`` (probabilities
    [M+1, N+1] over the tracker's bank rows and this frame's slots)."""

    def __init__(self, plans: dict[int, np.ndarray] | None = None, **kw):
        super().__init__(**kw)
        self.plans = plans or {}

    def associate(self, td: TensorDict) -> TensorDict:
        td = super().associate(td)
        t = int(round(float(td["timestamp"].reshape(-1)[0]) / 0.5))
        if t in self.plans:
            td.set(("out", "log_plan"), torch.log(torch.as_tensor(self.plans[t], dtype=torch.float32)
                                                 .clamp_min(1e-9)).unsqueeze(0))
        return td


def _run(cfg: OnlineConfig, frames: list[TensorDict], step: GeometricStep | None = None):
    step = step or GeometricStep(future_len=12, modes=2)
    tracker = OnlineTracker(ModelStep(step.associate, step.commit, 4, 2, 12), cfg, capacity=N)
    bank, out = tracker.new_bank(), []
    for f in frames:
        bank, _, boxes = tracker.step(f, bank, None)
        out.append((bank, boxes))
    return out


def test_gating_rejects_a_confident_pair_far_from_the_prediction():
    frames = [_frame(0, [(0.0, 0.0, 0.0, 0.0, 0.0, 0, 0.9)]), _frame(1, [(6.0, 0.0, 0.0, 0.0, 0.0, 0, 0.9)])]
    plan = np.full((N + 1, N + 1), 1e-6)
    plan[0, 0] = 0.99  # the plan insists: the parked car jumped 6 m
    step = lambda: ScriptedPlan({1: plan}, future_len=12, modes=2)  # noqa: E731
    free = _run(OnlineConfig(match_prob=0.5, birth_score=0.1), frames, step())
    assert free[1][1].track_id.tolist() == free[0][1].track_id.tolist()
    gated = _run(OnlineConfig(match_prob=0.5, birth_score=0.1, gate_m=GATES), frames, step())
    assert gated[1][1].track_id.tolist() != gated[0][1].track_id.tolist()


@pytest.mark.parametrize("vel_known", [False, True])
def test_unknown_velocity_widens_the_gate_of_a_track_seen_once(vel_known):
    """A car at 10 m/s from a detector without velocities (5 m per frame, reported [0, 0]): its path stands
    still, so the 2 m gate loses it unless ``unknown_velocity_speed`` widens it; never when velocities are known."""
    frames = [_frame(t, [(5.0 * t, 0.0, 0.0, 0.0, 0.0, 0, 0.9)]) for t in range(2)]
    for f in frames:
        f.set("vel_known", torch.tensor(vel_known))
    plan = np.full((N + 1, N + 1), 1e-6)
    plan[0, 0] = 0.99
    step = lambda: ScriptedPlan({1: plan}, future_len=12, modes=2)  # noqa: E731
    base = dict(match_prob=0.5, birth_score=0.1, gate_m=GATES)
    plain = _run(OnlineConfig(**base), frames, step())
    assert plain[1][1].track_id.tolist() != plain[0][1].track_id.tolist()
    wide = _run(OnlineConfig(**base, unknown_velocity_speed={"car": 8.0}), frames, step())
    assert (wide[1][1].track_id.tolist() == wide[0][1].track_id.tolist()) is not vel_known
    with pytest.raises(ValueError, match="unknown class.*'cars'"):
        OnlineConfig(**base, unknown_velocity_speed={"cars": 8.0})


def test_second_stage_picks_up_what_the_plan_left():
    frames = [_frame(t, [(0.3 * t, 0.0, 0.0, 0.6, 0.0, 0, 0.9)]) for t in range(3)]
    plan = np.full((N + 1, N + 1), 1e-6)  # the plan matches nothing at frame 1
    plan[:N, N] = 1.0
    plan[N, :N] = 1.0
    step = lambda: ScriptedPlan({1: plan}, future_len=12, modes=2)  # noqa: E731
    base = dict(match_prob=0.5, birth_score=0.1, gate_m=GATES)
    without = _run(OnlineConfig(**base), frames, step())
    assert without[1][1].track_id.tolist() != without[0][1].track_id.tolist()
    with_stage2 = _run(OnlineConfig(**base, second_stage_score=0.0), frames, step())
    ids = [b.track_id.tolist() for _, b in with_stage2]
    assert ids[0] == ids[1] == ids[2]


def test_tentative_tracks_report_after_min_hits():
    car = (0.0, 0.0, 0.0, 0.0, 0.0, 0, 0.9)
    blip = (20.0, 0.0, 0.0, 0.0, 0.0, 0, 0.9)
    frames = [_frame(0, [car]), _frame(1, [car]), _frame(2, [car]), _frame(3, [car, blip]), _frame(4, [car]),
              _frame(5, [car, blip]), _frame(6, [car, blip])]
    out = _run(OnlineConfig(match_prob=0.5, birth_score=0.1, min_hits=2), frames)
    reported = [len(b) for _, b in out]
    # the scene's first min_hits frames report everything; later a new track waits for its 2nd match: the
    # blip is not reported when it appears (frame 3), survives its miss (a tentative track lives max_age
    # frames, like the Kalman's) and is reported from its second match on (frame 5)
    assert reported == [1, 1, 1, 1, 1, 2, 2]
    assert int(out[3][0]["mask"].sum()) == 2
    assert out[5][1].track_id.tolist() == out[6][1].track_id.tolist()


def test_no_birth_on_top_of_a_live_track():
    car = (0.0, 0.0, 0.0, 0.0, 0.0, 0, 0.9)
    twin = (0.4, 0.0, 0.0, 0.0, 0.0, 0, 0.8)  # a duplicate detection 0.4 m away
    frames = [_frame(0, [car]), _frame(1, [car, twin])]
    plain = _run(OnlineConfig(match_prob=0.5, birth_score=0.1), frames)
    assert len(plain[1][1]) == 2
    suppressed = _run(OnlineConfig(match_prob=0.5, birth_score=0.1, gate_m=GATES, birth_suppress_scale=1.0), frames)
    assert len(suppressed[1][1]) == 1


@pytest.mark.parametrize("coast_history", [True, False])
def test_parked_car_missed_for_two_frames_keeps_id_yaw_and_real_history(coast_history):
    yaw = 2.0
    car = (100.0, 50.0, yaw, 0.0, 0.0, 0, 0.9)
    frames = [_frame(t, [car] if t not in (3, 4) else []) for t in range(7)]

    class Jitter(GeometricStep):
        """Centimetre-scale predicted steps in a random direction (a parked car's noise)."""

        def associate(self, td):
            td = super().associate(td)
            g = torch.Generator().manual_seed(int(float(td["timestamp"].reshape(-1)[0]) * 2))
            mu = td["out", "pred_trk"]
            mu[..., :2] += 0.01 * torch.randn(mu[..., :2].shape, generator=g).cumsum(-2)
            return td

    cfg = OnlineConfig(match_prob=0.5, birth_score=0.1, max_age=3, output_coasted=True,
                       coast_history=coast_history, coast_min_step_m=0.2)
    out = _run(cfg, frames, Jitter(future_len=12, modes=2))
    ids = {t: b.track_id.tolist() for t, (_, b) in enumerate(out)}
    assert ids[2] == ids[3] == ids[4] == ids[5] == ids[6]
    for t in (3, 4):  # coasted boxes: reported, heading kept though the predicted steps point anywhere
        assert out[t][1].slot.tolist() == [-1]
        assert abs(out[t][1].yaw[0] - yaw) < 1e-9
    bank = out[4][0]
    row = int(torch.nonzero(bank["mask"])[0])
    times = bank["hist_t"][row][bank["hist_mask"][row]].tolist()
    if coast_history:
        assert times[-1] == 2.0  # the coasted frames entered the history as if observed
    else:
        assert times == [0.0, 0.5, 1.0]  # only observed boxes, at their real times
        assert float(bank["t"][row]) == 1.0


@pytest.mark.parametrize("knobs, message", [
    ({"gate_m": {"car": 3.0}}, "eval.gate_m must give a gate"),
    ({"gate_m": GATES, "unknown_velocity_speed": {"lorry": 5.0}}, r"unknown class\(es\) \['lorry'\]"),
    ({"unknown_velocity_speed": {"car": 5.0}}, "needs eval.gate_m"),
    ({"assignment": "auction"}, "eval.assignment='auction'"),
])
def test_bad_tracker_knobs_are_refused_naming_the_knob(knobs, message):
    with pytest.raises(ValueError, match=message):
        OnlineConfig(**knobs)
