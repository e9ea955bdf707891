"""Pose invariance: moving the whole scene (ego included) changes nothing with STPE, something without."""

import math

import pytest
import torch

from model_fixtures import make_window, transform_window
from streammotp.model import ModelConfig, build_model, rollout

KEYS = ["affinity", "log_plan", "uncertainty", "pred_det", "prob_det", "pred_trk", "prob_trk"]


EXTENSIONS = dict(geo_affinity=True, motion_prior="cv", vel_flag=True)


def _outputs(stpe: bool, window, **extensions):
    """Two interaction and two decoder layers: the refinement from the previous layer's endpoints is covered too."""
    torch.manual_seed(0)
    model = build_model(ModelConfig(dim=32, heads=4, num_layers=2, pred_layers=2, num_modes=3, stpe=stpe,
                                    **extensions)).eval()
    with torch.no_grad():
        return rollout(model, window)


@pytest.fixture(scope="module")
def windows():
    w = make_window(batch=2, k=3, seed=3)
    return w, transform_window(w, theta=2.1, shift=(-3500.0, 2700.0))


def _max_diff(a, b, key):
    x, y = a.get(("out", key)), b.get(("out", key))
    finite = torch.isfinite(x)
    assert torch.equal(finite, torch.isfinite(y))
    return (x[finite] - y[finite]).abs().max().item()


@pytest.mark.parametrize("extensions", [{}, EXTENSIONS], ids=["paper", "extensions"])
def test_stpe_on_outputs_do_not_depend_on_scene_pose(windows, extensions):
    """The geometric affinity and the CV prior are built from relative poses too: still invariant."""
    a, b = _outputs(True, windows[0], **extensions), _outputs(True, windows[1], **extensions)
    for key in KEYS:
        assert _max_diff(a, b, key) < 1e-4, key
    # agent-frame predictions are large numbers (metres), so the bound above is meaningful
    assert a.get(("out", "pred_det"))[..., :2].abs().max() > 1.0


def test_stpe_off_outputs_change_with_scene_pose(windows):
    a, b = _outputs(False, windows[0]), _outputs(False, windows[1])
    assert _max_diff(a, b, "affinity") > 1e-3
    assert _max_diff(a, b, "pred_det") > 1e-3


def test_transform_really_moves_the_scene(windows):
    a, b = windows
    assert (a.get(("det", "xyz")) - b.get(("det", "xyz"))).abs().max() > 1000
    assert math.isclose((b.get("ego")[..., 2] - a.get("ego")[..., 2]).mean().item(), 2.1, abs_tol=1e-9)
