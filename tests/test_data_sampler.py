"""Window sampler + replay buffer: every window once per epoch, seeded, exact resume, disjoint ranks."""

import io

import pytest
import torch

from streammotp.data import DataConfig, DataError, load_frames, make_window_buffer
from streammotp.data.sampler import window_starts

from data_fixtures import TINY_TRAIN, TINY_VAL, TINY_VERSION, tiny_dataroot, tiny_gt_det  # noqa: F401

K, B = 2, 2


@pytest.fixture(scope="module")
def store(tiny_dataroot, tiny_gt_det):
    cfg = DataConfig(dataroot=str(tiny_dataroot), version=TINY_VERSION, train_split=TINY_TRAIN, val_split=TINY_VAL)
    return load_frames(cfg, tiny_gt_det)


def all_scenes(store):
    return list(range(len(store.scenes)))


def starts_of(batches):
    return [int(s) for b in batches for s in b["sample_idx"][:, 0]]


def test_epoch_visits_every_window_once_as_consecutive_frames(store):
    rb = make_window_buffer(store, all_scenes(store), slice_len=K, batch_size=B, seed=3)
    windows = sorted(window_starts(store, all_scenes(store), K).tolist())
    assert len(windows) == (6 - K + 1) + (5 - K + 1)
    batches = list(rb)
    assert len(batches) == rb.sampler.batches_per_epoch(B) == 5
    assert [b.shape for b in batches] == [torch.Size([B, K])] * 4 + [torch.Size([1, K])]
    assert sorted(starts_of(batches)) == windows
    for b in batches:
        assert (b["sample_idx"] == b["sample_idx"][:, :1] + torch.arange(K)).all()
        assert (b["scene_id"] == b["scene_id"][:, :1]).all()
        assert b["is_init"][:, 0].all() and not b["is_init"][:, 1:].any()
        assert b["det", "xyz"].shape[:2] == (b.shape[0], K)
    second = list(rb)
    assert sorted(starts_of(second)) == windows and starts_of(second) != starts_of(batches)


def test_seed_fixes_the_order(store):
    order = lambda seed: starts_of(make_window_buffer(store, all_scenes(store), K, B, seed=seed))  # noqa: E731
    assert order(1) == order(1) and order(1) != order(2)


def test_state_dict_round_trip_resumes_the_same_order(store):
    rb = make_window_buffer(store, all_scenes(store), K, B, seed=7)
    it = iter(rb)
    first = [next(it) for _ in range(2)]
    buf = io.BytesIO()
    torch.save({"sampler": rb.sampler.state_dict()}, buf)
    rest = list(it) + list(rb)  # the remainder of epoch 0, then all of epoch 1
    buf.seek(0)
    state = torch.load(buf, weights_only=True)["sampler"]
    resumed = make_window_buffer(store, all_scenes(store), K, B, seed=0)  # seed comes from the state
    resumed.sampler.load_state_dict(state)
    again = list(resumed) + list(resumed)
    assert starts_of(again) == starts_of(rest)
    assert len(starts_of(first)) + len(starts_of(rest[:3])) == 9


def test_ranks_are_disjoint_and_cover_every_window(store):
    windows = sorted(window_starts(store, all_scenes(store), K).tolist())
    per_rank = [starts_of(make_window_buffer(store, all_scenes(store), K, B, seed=5, rank=r, world_size=3))
                for r in range(3)]
    assert [len(p) for p in per_rank] == [3, 3, 3]
    assert sorted(sum(per_rank, [])) == windows
    two = [starts_of(make_window_buffer(store, all_scenes(store), K, B, seed=5, rank=r, world_size=2)) for r in range(2)]
    assert [len(p) for p in two] == [5, 5]  # 9 windows padded by one repeat so both ranks step together
    assert set(two[0]) | set(two[1]) == set(windows) and len(set(two[0]) & set(two[1])) <= 1


def test_drop_last_and_split_scenes(store):
    rb = make_window_buffer(store, store.split_scene_ids(TINY_TRAIN), K, B, seed=0, drop_last=True)
    batches = list(rb)
    assert len(batches) == 2 and all(b.shape == (B, K) for b in batches)  # 5 windows of scene-0001
    assert all((b["scene_id"] == 0).all() for b in batches)


@pytest.mark.filterwarnings("ignore:Got conflicting batch_sizes")
def test_sampler_errors_name_the_problem(store):
    with pytest.raises(DataError, match="rank 2"):
        make_window_buffer(store, all_scenes(store), K, B, rank=2, world_size=2)
    with pytest.raises(DataError, match="no window of slice_len=9"):
        make_window_buffer(store, all_scenes(store), 9, B)
    rb = make_window_buffer(store, all_scenes(store), K, B)
    with pytest.raises(DataError, match="num_windows"):
        rb.sampler.load_state_dict({**rb.sampler.state_dict(), "num_windows": 99})
    with pytest.raises(DataError, match="multiple of slice_len"):
        rb.sample(3)
