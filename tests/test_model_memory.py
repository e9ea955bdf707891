"""Memory bank: FIFO order and length, a track's memory follows it across slots, is_init clears it,
unseen tracks are kept until their memory is too old."""

import torch

from model_fixtures import make_window
from streammotp.model import ModelConfig, build_model
from streammotp.model.memory import empty_state, read_memory, reset_state, write_memory

CFG = ModelConfig(dim=4, heads=1, memory_len=2, memory_max_age_s=1.2)


def _write(state, feats, ids, t):
    ids = torch.tensor([ids])
    valid = ids >= 0
    return write_memory(state, torch.tensor([feats], dtype=torch.float32).unsqueeze(-1).expand(1, -1, 4), ids, valid,
                        torch.tensor([[10.0 * t, 0.0, 0.1 * t]], dtype=torch.float64), torch.tensor([t], dtype=torch.float64), CFG)


def _mem_of(state, track):
    mem, mask, ego, t = read_memory(state, torch.tensor([[track]]), torch.tensor([[True]]))
    return mem[0, 0, :, 0].tolist(), mask[0, 0].tolist(), t[0, 0].tolist()


def test_fifo_order_length_and_slot_following():
    s = empty_state(1, 3, CFG)
    s = _write(s, [1.0, 2.0, 0.0], [7, 8, -1], 0.0)
    s = _write(s, [0.0, 3.0, 4.0], [-1, 7, 8], 0.5)   # tracks 7 and 8 moved to other slots
    s = _write(s, [5.0, 0.0, 6.0], [7, -1, 9], 1.0)
    assert _mem_of(s, 7) == ([3.0, 5.0], [True, True], [0.5, 1.0])   # newest last, length F
    assert _mem_of(s, 9) == ([0.0, 6.0], [False, True], [0.0, 1.0])
    assert _mem_of(s, 8)[0] == [2.0, 4.0]                            # unseen track kept (carried)
    assert sorted(s.get("mem_id")[0].tolist()) == [7, 8, 9]
    s = _write(s, [0.0, 0.0, 0.0], [-1, -1, -1], 1.8)
    assert 8 not in s.get("mem_id")[0].tolist()                      # newest entry 1.3 s old > max age
    assert 7 in s.get("mem_id")[0].tolist()


def test_is_init_clears_only_its_row():
    s = empty_state(2, 3, CFG)
    ids = torch.tensor([[1, 2, -1], [3, -1, -1]])
    s = write_memory(s, torch.ones(2, 3, 4), ids, ids >= 0, torch.zeros(2, 3, dtype=torch.float64),
                     torch.zeros(2, dtype=torch.float64), CFG)
    r = reset_state(s, torch.tensor([[True], [False]]), 2, 3, CFG)
    assert (r.get("mem_id")[0] == -1).all() and not r.get("mem_mask")[0].any()
    assert r.get("mem_id")[1].tolist() == [3, -1, -1] and r.get("mem_mask")[1, 0].tolist() == [False, True]


def test_model_memory_tracks_ids_through_steps_and_is_init():
    torch.manual_seed(0)
    model = build_model(ModelConfig(dim=16, heads=2, num_layers=1, pred_layers=1, num_modes=2, memory_len=2))
    w = make_window(batch=1, k=3, seed=5)
    state = None
    for t in range(3):
        td = w[:, t].clone(recurse=False)
        td.set(("det", "id"), td.get(("det", "gt_inst")))
        if state is not None:
            td.set("state", state)
        td = model.step(td)
        state = td.get(("next", "state"))
        ids = td.get(("det", "gt_inst"))[0]
        slots = torch.nonzero(ids >= 0).flatten()
        assert state.get("mem_id")[0, slots].tolist() == ids[slots].tolist()
        # the newest memory entry of a track is the feature its proposal had at this step
        torch.testing.assert_close(state.get("mem")[0, slots, -1], td.get(("out", "feat_det"))[0, slots])
    assert state.get("mem_mask")[0, slots].any(-1).all()
    # the tracks the tracklets refer to at the next frame are found in memory
    td = w[:, 0].clone(recurse=False)
    td.set("state", state)
    td.set("is_init", torch.tensor([[True]]))
    td.set(("det", "id"), td.get(("det", "gt_inst")))
    td = model.step(td)
    assert (td.get(("state", "mem_id")) == -1).all()
