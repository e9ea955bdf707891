"""Sweep files, launcher/sweeper configs and the pieces of the sweep command (no training)."""

import json
import os
import socket
import subprocess
import sys

import pytest
from streammotp.experiments import spec as spec_mod
from streammotp.experiments.cell import SweepContext
from streammotp.experiments.cellkey import cell_hash
from streammotp.experiments.history import IDENTITY, effective_status
from streammotp.experiments.sweep import _is_sweep_value, cell_command, parse_args
from streammotp.hydra_app import compose
from streammotp.resources import sweeps_dir

PAPER_TABLES = ("overall", "ablation", "slice_memory", "memory_length", "detectors")


def _compose(overrides, hydra=False):
    return compose(overrides=overrides, return_hydra_config=hydra)


@pytest.mark.parametrize("name", [*PAPER_TABLES, "search"])
def test_sweep_file_composes_every_cell(name, tmp_path, monkeypatch):
    """Each file loads, states both scales, and every cell of its grid composes under Hydra."""
    monkeypatch.setenv("STREAMMOTP_HOME", str(tmp_path))
    s = spec_mod.load(name)
    assert s.scale("small").description and s.scale("paper").description
    assert s.metrics and s.rows
    cmd = cell_command(s, parse_args([name]), s.scale("small").seeds, tmp_path / "sweep")
    fixed = [o for o in cmd[4:] if not spec_mod.override_key(o).startswith("hydra") and not _is_sweep_value(o)]
    from omegaconf import OmegaConf

    for choice in list(s.cells) or [None]:
        cfg = _compose(fixed + ([f"experiment={choice}"] if choice else []))
        for key, values in s.grid.items():  # every grid value is accepted by the config
            for v in values:
                _compose(fixed + [f"{key}={v}"] + ([f"experiment={choice}"] if choice else []))
        for row in s.rows:  # rows are config keys the cell runs record as params, or a run-identity name
            if row not in s.grid and row not in IDENTITY:
                assert OmegaConf.select(cfg, row) is not None, f"{name}: row key {row} is not in the config"


def test_ablation_rows_are_the_papers_five():
    s = spec_mod.load("ablation")
    rows = []
    for choice in s.cells:
        cfg = _compose([f"experiment={choice}"])
        rows.append((cfg.model.memory_len > 0, cfg.model.stpe, cfg.model.dual_stream))
    assert rows == [(False, False, False), (False, True, True), (True, False, True), (True, True, False), (True, True, True)]


def test_overall_settings_use_the_right_detector():
    for choice, det, setting, base in [("overall/streammotp_setting1", "gt", "one_step", None),
                                       ("overall/streammotp_setting2", "megvii", "multi_step", None),
                                       ("overall/kalman_setting2", "megvii", "multi_step", "kalman")]:
        cfg = _compose([f"experiment={choice}"])
        assert (cfg.detector.name, cfg.eval.setting, cfg.baseline) == (det, setting, base)


@pytest.mark.parametrize("launcher,target,field,value", [
    ("parallel", "JoblibLauncher", "n_jobs", 2),
    ("local_jobs", "LocalLauncher", "tasks_per_node", 1),
    ("slurm", "SlurmLauncher", "max_num_timeout", 3),
])
def test_launcher_choices_extend_the_plugins(launcher, target, field, value):
    cfg = _compose([f"hydra/launcher={launcher}"], hydra=True)
    assert cfg.hydra.launcher._target_.endswith(target)
    assert cfg.hydra.launcher[field] == value
    with pytest.raises(Exception, match="abc"):  # the plugin's typed schema is enforced
        _compose([f"hydra/launcher={launcher}", f"hydra.launcher.{field}=abc"], hydra=True)


def test_optuna_search_is_in_memory():
    s = spec_mod.load("search")
    over = [o for o in s.sweep_overrides((0,)) if not _is_sweep_value(o) or o.startswith("hydra")]
    cfg = _compose([o for o in over if not _is_sweep_value(o)], hydra=True)
    assert "optuna" in cfg.hydra.sweeper._target_.lower()
    assert cfg.hydra.sweeper.storage is None and cfg.hydra.sweeper.direction == "maximize"
    assert set(s.search.params) <= set(s.rows)


def test_spec_errors_name_file_and_field(tmp_path):
    base = {"name": "x", "rows": ["model.dim"], "metrics": ["amota"], "grid": {"model.dim": [8]},
            "scales": {"small": {"seeds": [0]}, "paper": {"seeds": [0]}}}
    for broken, msg in [({**base, "colour": 1}, "unknown field"), ({**base, "scales": {"small": {}}}, "'paper'"),
                        ({k: v for k, v in base.items() if k != "metrics"}, "missing field 'metrics'"),
                        ({**base, "grid": {"model.dim": []}}, "grid.model.dim is empty"),
                        ({**base, "name": "../../x"}, "must be a plain file name"),
                        ({**base, "grid": None, "search": {"objective": "amota", "direction": "up", "params": {"a": "b"}}},
                         "search.direction")]:
        path = tmp_path / "x.yaml"
        path.write_text(json.dumps(broken))
        with pytest.raises(ValueError, match=msg) as err:
            spec_mod.load(str(path))
        assert str(path) in str(err.value)
    with pytest.raises(FileNotFoundError, match="known sweeps"):
        spec_mod.load("no_such_table")


def test_sweep_arguments_and_override_merging():
    a = parse_args(["ablation", "sweep.seeds=[0,1,2]", "sweep.scale=paper", "hydra/launcher=parallel", "seed=5"])
    assert a.seeds == [0, 1, 2] and a.scale == "paper" and a.launcher == "parallel" and a.overrides[-1] == "seed=5"
    with pytest.raises(ValueError, match="unknown sweep argument 'sweep.seed'"):
        parse_args(["ablation", "sweep.seed=1"])
    for bad, msg in [("sweep.nproc=two", "sweep.nproc=two: Value 'two'"), ("sweep.seeds=[0,x]", "sweep.seeds=\\[0,x\\]: "),
                     ("sweep.new=maybe", "sweep.new=maybe: "), ("sweep.seeds=[]", "no seeds"), ("sweep.new", "sweep.key=value")]:
        with pytest.raises(ValueError, match=msg) as err:
            parse_args(["ablation", bad])
        assert "\n" not in str(err.value)
    b = parse_args(["ablation", "sweep.nproc=2", "sweep.new=true", "sweep.dry_run=false", "train.epochs=3"])
    assert (b.nproc, b.new, b.dry_run, b.seeds, b.scale, b.overrides) == (2, True, False, None, "small", ("train.epochs=3",))
    assert spec_mod.merge_overrides(["a=1", "b=2"], ["a=3", "+c=4"], ["c=5"]) == ["b=2", "a=3", "c=5"]
    assert _is_sweep_value("model.dim=16,32") and not _is_sweep_value("train.betas=[0.9,0.99]")
    assert _is_sweep_value("train.lr=interval(1e-4, 1e-3)")


def test_cell_hash_ignores_where_and_sees_what():
    cfg = {"model": {"memory_len": 2, "dim": 16}, "seed": 0, "logger": {"tracking_uri": "a"}, "paths": {"root": "/x"},
           "resume": None, "eval": {"out_dir": "/o", "setting": "multi_step"}}
    moved = json.loads(json.dumps(cfg))
    moved["logger"]["tracking_uri"], moved["paths"]["root"], moved["eval"]["out_dir"], moved["resume"] = "b", "/y", "/p", "r"
    reordered = {k: cfg[k] for k in reversed(list(cfg))}
    assert cell_hash(cfg) == cell_hash(moved) == cell_hash(reordered)
    for key, value in [("model", {"memory_len": 0, "dim": 16}), ("seed", 1), ("eval", {"out_dir": "/o", "setting": "one_step"})]:
        assert cell_hash({**cfg, key: value}) != cell_hash(cfg)


def test_sweep_context_is_a_config_node_outside_the_cell_hash():
    """What the sweep command puts on a cell's command line comes back as the cell's ``sweep`` node, and
    leaves its hash as it was without the node (cells finished before the node existed are found)."""
    from omegaconf import OmegaConf

    ctx = SweepContext("tiny, it's", "0123abcd", 2, "amota", ("experiment", "model.memory_len", "seed"))
    fixed = ["paths.root=/x", "model.memory_len=0"]
    plain, in_sweep = _compose(fixed), _compose(fixed + ctx.overrides())
    assert SweepContext.from_config(in_sweep.sweep) == ctx
    assert SweepContext.from_config(plain.sweep) == SweepContext(None, None, 1, None, ())
    config = OmegaConf.to_container(in_sweep, resolve=True)
    without = {k: v for k, v in OmegaConf.to_container(plain, resolve=True).items() if k != "sweep"}
    assert config["sweep"]["run"] == "0123abcd"
    assert cell_hash(config) == cell_hash(OmegaConf.to_container(plain, resolve=True)) == cell_hash(without)
    assert cell_hash(config) != cell_hash(OmegaConf.to_container(_compose(["paths.root=/x"]), resolve=True))


def test_dead_by_pid_on_this_host():
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    host = socket.gethostname()
    now = 1000.0
    tags = {"streammotp.heartbeat": "990", "streammotp.pid": str(proc.pid), "streammotp.host": host}
    assert effective_status("RUNNING", tags, now=now) == "dead"  # fresh beat, but its process is gone
    assert effective_status("RUNNING", {**tags, "streammotp.pid": str(os.getpid())}, now=now) == "running"
    assert effective_status("RUNNING", {**tags, "streammotp.pid": str(os.getpid())}, now=now + 500) == "dead"
    assert effective_status("KILLED", tags, now=now) == "killed"


def test_sweep_plot(tmp_path):
    from streammotp.experiments.history import RunRecord
    from streammotp.experiments.plots import sweep_plot
    from streammotp.experiments.tables import group

    runs = [RunRecord(f"r{i}", "e", "", "finished", "FINISHED", None, None,
                      params={"data.slice_len": str(k), "model.memory_len": str(m)},
                      metrics={"minade_k6_3s": 1.0 / k + 0.1 * m + 0.01 * s})
            for i, (k, m, s) in enumerate([(k, m, s) for k in (3, 5, 10) for m in (0, 2) for s in (0, 1)])]
    table = group(runs, ["data.slice_len", "model.memory_len"], ["minade_k6_3s"])
    path = sweep_plot(table, spec_mod.PlotSpec("data.slice_len", ("minade_k6_3s",), "model.memory_len"), tmp_path / "p.png")
    assert path is not None and path.stat().st_size > 5000
    assert sweep_plot(table, spec_mod.PlotSpec("train.lr", ("minade_k6_3s",)), tmp_path / "q.png") is None


def test_sweep_plot_keeps_the_table_order_and_its_whole_title():
    from matplotlib.text import Text

    from streammotp.experiments.history import RunRecord
    from streammotp.experiments.plots import sweep_figure
    from streammotp.experiments.tables import group

    order = ["megvii", "gt", "centerpoint"]  # the sweep's grid order, not sorted
    runs = [RunRecord(f"r{i}", "e", "", "finished", "FINISHED", None, None, params={"detector": d},
                      metrics={"amota": 0.1 * i}) for i, d in enumerate(order)]
    title = "detectors sweep, scale small, 3 seeds: AMOTA of the learned tracker against the detector it reads, " * 2
    table = group(runs, ["detector"], ["amota"], row_order=[(d,) for d in order], title=title.strip())
    fig = sweep_figure(table, spec_mod.PlotSpec("detector", ("amota",)))
    [ax] = fig.axes
    assert [t.get_text() for t in ax.get_xticklabels()] == order
    [bars] = ax.containers
    line = bars.lines[0]
    assert list(line.get_xdata()) == [0, 1, 2] and list(line.get_ydata()) == pytest.approx([0.0, 0.1, 0.2])
    fig.canvas.draw()
    [sup] = [t for t in fig.findobj(Text) if t.get_text().replace("\n", " ") == title.strip()]
    box, page = sup.get_window_extent(), fig.bbox
    assert page.x0 <= box.x0 and box.x1 <= page.x1 and box.y1 <= page.y1, "the title is cut"


def test_sweep_key_continues_only_the_same_sweep():
    from streammotp.experiments.sweep import sweep_key

    s = spec_mod.load("memory_length")
    base = sweep_key(s, parse_args(["memory_length"]))
    assert base == sweep_key(s, parse_args(["memory_length", "sweep.seeds=[0,1,2]", "hydra/launcher=parallel"]))
    assert base != sweep_key(s, parse_args(["memory_length", "train.epochs=3"]))
    assert base != sweep_key(s, parse_args(["memory_length", "sweep.scale=paper"]))


def test_interrupted_cell_run_gets_the_params_it_lacks(tmp_path, monkeypatch):
    """A cell killed between creating its run and logging its params is resumed with all of them; a
    resumed cell that has them keeps them (real local MLflow store)."""
    from streammotp.engine import mlflow_store as ms
    from streammotp.experiments import tags
    from streammotp.experiments.cell import find_cells, open_cell_run

    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    store = ms.resolve_store(tmp_path)
    client = ms.connect(store)
    exp = ms.experiment_id(client, store, "cells")
    cell_tags = {tags.TAG_KIND: tags.KIND_CELL, tags.CELL_HASH: "abc", tags.STAGE: "train"}
    params = {"model.memory_len": 2, "train.epochs": 3, "experiment": "none"}
    bare = ms.RunLogger(client, exp, run_name="cell:killed", tags=cell_tags)  # killed before log_params
    bare.close("KILLED")
    [prior] = find_cells(client, exp, "abc", None)
    assert client.get_run(prior.info.run_id).data.params == {}
    cell = open_cell_run(client, exp, prior.info.run_id, "cell:killed", cell_tags, params, None)
    cell.close("KILLED")
    want = {k: str(v) for k, v in params.items()}
    assert client.get_run(cell.run_id).data.params == want and cell.run_id == prior.info.run_id
    again = open_cell_run(client, exp, cell.run_id, "cell:killed", cell_tags, params, None)
    again.close("FINISHED")
    assert client.get_run(cell.run_id).data.params == want
    fresh = open_cell_run(client, exp, None, "cell:new", cell_tags, params, None)
    fresh.close("FINISHED")
    assert client.get_run(fresh.run_id).data.params == want and fresh.run_id != cell.run_id


@pytest.mark.parametrize("name", [*PAPER_TABLES, "search"])
def test_small_scale_is_the_shared_base_plus_the_sweeps_delta(name):
    """Every small scale builds on sweeps/scales/small.yaml: its overrides are the base's (less the keys
    the sweep sweeps), then its own delta; the file states its time per cell (null: not measured)."""
    from omegaconf import OmegaConf

    raw = OmegaConf.to_container(OmegaConf.load(sweeps_dir() / f"{name}.yaml"))["scales"]["small"]
    assert raw["base"] == "small" and "minutes_per_cell" in raw
    base = spec_mod.load_base("small")
    s = spec_mod.load(name)
    swept = {*s.grid, *(s.search.params if s.search else ()), "experiment", "seed"}
    delta = tuple(raw.get("overrides", []))
    small = s.scale("small")
    kept = [o for o in base["overrides"] if spec_mod.override_key(o) not in swept]
    assert small.delta == delta and small.overrides == tuple(spec_mod.merge_overrides(kept, delta))
    assert small.seeds == base["seeds"] and small.description.startswith(base["description"])
    assert not set(delta) & set(base["overrides"]), "a delta repeats the base"
    budget = {spec_mod.override_key(o): o.split("=", 1)[1] for o in small.overrides}
    assert budget["train.epochs"] and budget["train.steps_per_epoch"], "the budget is a number of steps"


def test_scale_delta_copying_the_base_is_refused(tmp_path):
    base = spec_mod.load_base("small")
    spec = {"name": "x", "rows": ["model.dim"], "metrics": ["amota"], "grid": {"model.dim": [8, 16]},
            "scales": {"small": {"base": "small", "overrides": ["model.heads=2"]}, "paper": {"seeds": [0]}}}
    path = tmp_path / "x.yaml"
    path.write_text(json.dumps(spec))
    small = spec_mod.load(str(path)).scale("small")
    assert "model.heads=2" in small.overrides and "model.heads=4" not in small.overrides
    assert not any(o.startswith("model.dim=") for o in small.overrides), "the swept key is the sweep's"
    spec["scales"]["small"]["overrides"] = [base["overrides"][0]]
    path.write_text(json.dumps(spec))
    with pytest.raises(ValueError, match=r"scales\.small\.overrides.*repeat the base scale 'small'"):
        spec_mod.load(str(path))
    spec["scales"]["small"] = {"base": "tiny"}
    path.write_text(json.dumps(spec))
    with pytest.raises(ValueError, match="no base scale 'tiny'.*known: \\['small'\\]"):
        spec_mod.load(str(path))


def test_training_cut_short_by_max_minutes_does_not_count():
    """A training run that FINISHED on the safety cap (end reason time_limit) is resumed, not reused, and
    its cell fails naming the cap; one that trained all its steps counts."""
    from mlflow.entities import Run, RunData, RunInfo, RunTag

    from streammotp.engine.mlflow_store import TAG_END_REASON
    from streammotp.experiments.cell import check_full_budget, cut_short

    def run(reason):
        info = RunInfo(run_id="r1", experiment_id="0", user_id="u", status="FINISHED", start_time=0, end_time=1,
                       lifecycle_stage="active")
        return Run(info, RunData(tags=[RunTag(TAG_END_REASON, reason)]))

    assert cut_short(run("time_limit")) and not cut_short(run("finished"))
    with pytest.raises(RuntimeError, match=r"r1 hit the safety cap train.max_minutes=30 .*does not count"):
        check_full_budget(run("time_limit"), 30)
    check_full_budget(run("finished"), 30)
