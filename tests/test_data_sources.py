"""``data.sources``: training on several dataroots at once. The weighted window sampler (each source's
share of an epoch, seeded order, exact resume, ranks), the combined frame store (one N, renumbered
scenes and rows), and the training engine drawing an epoch's windows from each source at its weight."""

import io
import json
from pathlib import Path

import pytest
import torch

from data_fixtures import TINY_TRAIN, TINY_VAL, TINY_VERSION, gt_detections, tiny_dataroot, tiny_gt_det, write_json  # noqa: F401
from data_fixtures import write_tiny_dataroot
from streammotp.data import DataError
from streammotp.data.sampler import WeightedWindowSampler, source_quotas

TINY_MODEL = ["model.dim=16", "model.heads=2", "model.num_layers=1", "model.pred_layers=1", "model.neighbours=4",
              "model.num_modes=3", "model.free_modes=1"]


def _epoch(sampler, windows_per_batch: int) -> list[int]:
    ids = []
    for _ in range(sampler.batches_per_epoch(windows_per_batch)):
        _, info = sampler.sample(None, windows_per_batch * sampler.slice_len)
        ids += info["window"].tolist()
    return ids


def test_quotas_follow_the_weights():
    assert source_quotas([1, 1], 10) == [5, 5]
    assert source_quotas([3, 1], 9) == [7, 2]  # 6.75 / 2.25: the larger remainder gets the spare window
    assert source_quotas([1, 1, 1], 10) == [4, 3, 3]
    assert sum(source_quotas([0.2, 0.7, 0.1], 37)) == 37


def test_weighted_sampler_epochs_resume_and_ranks():
    starts = [torch.arange(0, 10), torch.arange(100, 130)]  # 10 + 30 windows
    s = WeightedWindowSampler(starts, [3.0, 1.0], slice_len=2, seed=7)
    for epoch in range(2):
        ids = torch.tensor(_epoch(s, 4))
        per_source = torch.bincount(s.source_of(ids), minlength=2).tolist()
        assert per_source == [30, 10]  # the small source goes round three times, the large one shows a third
        assert len(set(ids[s.source_of(ids) == 1].tolist())) == 10  # without replacement inside the share
    again = WeightedWindowSampler(starts, [3.0, 1.0], slice_len=2, seed=7)
    assert _epoch(again, 4) == s.epoch_order(0).tolist()  # (seed, epoch) decide the order
    assert WeightedWindowSampler(starts, [3.0, 1.0], 2, seed=8).epoch_order(0).tolist() != again.epoch_order(0).tolist()
    # exact resume: the state (plain types, weights_only-safe) continues the same order mid-epoch
    first = WeightedWindowSampler(starts, [3.0, 1.0], slice_len=2, seed=7)
    head = [first.sample(None, 8)[1]["window"].tolist() for _ in range(3)]
    buf = io.BytesIO()
    torch.save({"sampler": first.state_dict()}, buf)
    buf.seek(0)
    resumed = WeightedWindowSampler(starts, [3.0, 1.0], slice_len=2, seed=0)
    resumed.load_state_dict(torch.load(buf, weights_only=True)["sampler"])
    assert sum(head, []) + _epoch_rest(resumed, 4) == first.epoch_order(0).tolist()
    with pytest.raises(DataError, match="weights"):
        WeightedWindowSampler(starts, [1.0, 1.0], slice_len=2).load_state_dict(first.state_dict())
    ranks = [WeightedWindowSampler(starts, [3.0, 1.0], 2, seed=7, rank=r, world_size=2).epoch_windows(0) for r in (0, 1)]
    assert sorted(torch.cat(ranks).tolist()) == sorted(first.epoch_order(0).tolist())
    with pytest.raises(DataError, match=r"data.sources\[1\].weight"):
        WeightedWindowSampler(starts, [1.0, 0.0], slice_len=2)


def _epoch_rest(sampler, windows_per_batch: int) -> list[int]:
    ids = []
    while True:
        _, info = sampler.sample(None, windows_per_batch * sampler.slice_len)
        ids += info["window"].tolist()
        if sampler.ran_out:
            return ids


@pytest.fixture(scope="module")
def second_root(tmp_path_factory) -> tuple[Path, Path]:
    """A second hand-made dataroot, longer scenes, and GT-derived detections with every box three times
    (so its frames need more detection slots than the first dataroot's)."""
    root = write_tiny_dataroot(tmp_path_factory.mktemp("second") / "root", frames={"scene-0001": 9, "scene-0002": 4})
    det = gt_detections(root, TINY_VERSION, noise_m=0.1, seed=3)
    for boxes in det["results"].values():
        boxes += [{**b, "translation": [b["translation"][0] + dx, *b["translation"][1:]]} for b in list(boxes)
                  for dx in (0.4, 0.8)]
    return root, write_json(root.parent / "det.json", det)


def test_training_draws_each_source_at_its_weight(tiny_dataroot, tiny_gt_det, second_root, tmp_path):  # noqa: F811
    """The engine's batches over one epoch: 1 : 3 weights over 4 + 7 windows of k=3 -> 3 and 8 windows."""

    from streammotp.engine.components import TrainInputs, build_components
    from streammotp.engine.distributed import DistContext
    from streammotp.config_types import build
    from streammotp.engine.config import TrainConfig
    from streammotp.hydra_app import compose

    root2, det2 = second_root
    sources = (f"data.sources=[{{weight:1}},{{dataroot:{root2},version:{TINY_VERSION},split:{TINY_TRAIN},"
               f"detections:{det2},weight:3}}]")
    overrides = ["data=nuscenes", f"data.dataroot={tiny_dataroot}", f"data.version={TINY_VERSION}",
                 f"data.train_split={TINY_TRAIN}", f"data.val_split={TINY_VAL}", "data.future_len=2",
                 "data.history_len=2", "detector=json", f"detector.path={tiny_gt_det}", sources, *TINY_MODEL,
                 "train.batch_size=2", "train.online_eval=false", f"paths.root={tmp_path}"]
    cfg = compose(overrides=overrides)

    train_cfg = build(TrainConfig, cfg.train, "train")
    parts = build_components(TrainInputs.from_config(cfg), train_cfg, DistContext(0, 1, 0, torch.device("cpu")), None)
    store = parts.store
    names = [s.name for s in store.scenes]
    assert names == ["scene-0002", "source0/scene-0001", "source1/scene-0001"]  # main val scene, then the sources
    assert store.split_scene_ids("source0") == [1] and store.split_scene_ids("source1") == [2]
    assert store.max_objects == 16  # the second dataroot's derived N (up to 12 boxes) for all; the first's alone is 8
    assert store.frames["det", "mask"].shape[-1] == 16 and store.frames["det", "mask"][0].sum() <= 8
    assert torch.equal(store.frames["sample_idx"], torch.arange(len(store.frames)))
    for sid, s in enumerate(store.scenes):
        assert (store.frames["scene_id"][s.start:s.stop] == sid).all()
    assert store.index["sources"][1]["dataroot"] == str(root2) and store.index["sources"][1]["weight"] == 3.0
    counts = {0: 0, 1: 0}
    for window in parts.batches.iterate(0):
        for sid in window["scene_id"][:, 0].tolist():
            counts[sid - 1] += 1
        assert window["is_init"][:, 0].all()
    assert counts == dict(enumerate(source_quotas([1, 3], 4 + 7)))  # {0: 3, 1: 8}
    assert json.loads(json.dumps(parts.batches.state_dict()))["weights"] == [1.0, 3.0]


def test_bad_sources_are_named(tiny_dataroot, tiny_gt_det):  # noqa: F811
    from streammotp.data import DataConfig
    from streammotp.data.sources import parse_sources

    data = DataConfig(dataroot=str(tiny_dataroot), version=TINY_VERSION, train_split=TINY_TRAIN)
    with pytest.raises(DataError, match=r"data.sources\[0\].weight is missing"):
        parse_sources([{"split": TINY_TRAIN}], data, str(tiny_gt_det))
    with pytest.raises(DataError, match=r"data.sources\[1\]: unknown key\(s\) \['wieght'\]"):
        parse_sources([{"weight": 1}, {"wieght": 1}], data, str(tiny_gt_det))
    with pytest.raises(DataError, match=r"data.sources\[0\].detections: /nope.json"):
        parse_sources([{"weight": 1, "detections": "/nope.json"}], data, str(tiny_gt_det))
    (src,) = parse_sources([{"weight": 2}], data, str(tiny_gt_det))
    assert (src.dataroot, src.split, src.detections, src.weight) == (str(tiny_dataroot), TINY_TRAIN, str(tiny_gt_det), 2.0)
