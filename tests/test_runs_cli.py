"""motp-runs on a real local MLflow store whose runs the test creates through the MLflow API: tables, status,
and runs one can tell apart (names and columns from what a run computed on, `--best` / `--group-by` refusing runs
scored on different things, unknown keys refused with the known ones, a resume's edits shown, the prediction scope
beside every metric set, no store made where there is none)."""

import json
import time

import pytest

from streammotp.engine import mlflow_store as ms
from streammotp.engine.run_identity import RunIdentity
from streammotp.experiments import runs_cli, tags


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A sqlite store with: a sweep parent, 2 rows x 2 seeds of finished cells, one failed cell,
    one dead RUNNING cell (stale heartbeat), and one finished train run with a checkpoint tag."""
    root = tmp_path_factory.mktemp("runs_store")
    st = ms.resolve_store(root, f"sqlite:///{root}/mlflow.db")
    client = ms.connect(st)
    exp = ms.experiment_id(client, st, "streammotp")
    parent = client.create_run(exp, run_name="sweep-demo", tags={
        tags.TAG_KIND: tags.KIND_SWEEP, tags.TAG_SWEEP: "demo", tags.SWEEP_SCALE: "small",
        tags.SWEEP_ROWS: json.dumps(["model.memory_len"]), tags.SWEEP_METRICS: json.dumps(["amota", "minade_k6_3s"]),
        tags.SWEEP_GRID: json.dumps({"row_order": [["2"], ["0"]]}),
    }).info.run_id
    train = client.create_run(exp, run_name="train-best", tags={tags.TAG_KIND: "train",
                                                                 tags.TAG_CHECKPOINT: str(root / "ckpt" / "last.pt")})
    client.set_terminated(train.info.run_id, "FINISHED")
    values = {("0", 0): (0.50, 0.90), ("0", 1): (0.52, 0.80), ("2", 0): (0.60, 0.40), ("2", 1): (0.64, 0.50)}
    for (mem, seed), (amota, ade) in values.items():
        run = client.create_run(exp, run_name=f"m{mem}-s{seed}", tags={
            tags.TAG_KIND: tags.KIND_CELL, tags.TAG_SWEEP: "demo", tags.PARENT: parent,
            tags.TAG_TRAIN_RUN: train.info.run_id if (mem, seed) == ("2", 0) else "x"})
        client.log_param(run.info.run_id, "model.memory_len", mem)
        client.log_param(run.info.run_id, "seed", str(seed))
        client.log_metric(run.info.run_id, "amota", amota)
        client.log_metric(run.info.run_id, "minade_k6_3s", ade)
        client.set_terminated(run.info.run_id, "FINISHED")
    failed = client.create_run(exp, run_name="m0-s2-failed", tags={tags.TAG_KIND: tags.KIND_CELL, tags.TAG_SWEEP: "demo",
                                                                   tags.PARENT: parent})
    client.log_param(failed.info.run_id, "model.memory_len", "0")
    client.log_metric(failed.info.run_id, "amota", 0.0)
    client.set_terminated(failed.info.run_id, "FAILED")
    dead = client.create_run(exp, run_name="m2-s2-dead", tags={
        tags.TAG_KIND: tags.KIND_CELL, tags.TAG_SWEEP: "demo", tags.PARENT: parent,
        ms.TAG_HEARTBEAT: f"{time.time() - 3600:.3f}", ms.TAG_PID: "999999", ms.TAG_HOST: "elsewhere"})
    client.log_param(dead.info.run_id, "model.memory_len", "2")
    client.log_metric(dead.info.run_id, "amota", 0.99)
    alive = ms.RunLogger(client, exp, run_name="live-train", tags={tags.TAG_KIND: "train"}, heartbeat_s=30)
    yield {"uri": st.tracking_uri, "root": root, "dead": dead.info.run_id, "failed": failed.info.run_id,
           "train": train.info.run_id, "alive": alive.run_id, "parent": parent, **_identified_runs(client, exp)}
    alive.close()


SYNTH_GT = RunIdentity("eval", "streammotp", "synth", "synth_val", "gt", "multi_step", "vehicle", None)
EVALS = [  # (identity, overrides, amota, eval.max_age)
    (SYNTH_GT, ["seed=0"], 0.61, "3"),
    (SYNTH_GT, ["seed=1"], 0.63, "3"),
    (RunIdentity("eval", "kalman", "synth", "synth_val", "gt", "multi_step", "vehicle", None), [], 0.58, "3"),
    (RunIdentity("eval", "streammotp", "synth", "synth_val", "centerpoint", "multi_step", "vehicle", None), [], 0.40, "3"),
    (RunIdentity("eval", "kalman", "mini", "mini_val", "megvii", "multi_step", "vehicle", 0.6), [], 0.90, "3"),
]


def _identified_runs(client, exp) -> dict:
    """Finished eval runs named and tagged by RunIdentity, on 3 (dataset, split, setting, detector) combinations,
    and a training run resumed twice with edited settings."""
    ids = []
    for identity, overrides, amota, max_age in EVALS:
        run = client.create_run(exp, run_name=identity.name(overrides), tags={tags.TAG_KIND: "eval", **identity.tags()})
        client.log_param(run.info.run_id, "eval.max_age", max_age)
        client.log_param(run.info.run_id, "model.dim", "64")
        client.log_metric(run.info.run_id, "amota", amota)
        client.set_terminated(run.info.run_id, "FINISHED")
        ids.append(run.info.run_id)
    train = RunIdentity("train", "streammotp", "synth", "synth_train", "gt")
    run = client.create_run(exp, run_name=train.name(["train.epochs=3"]), tags={tags.TAG_KIND: "train", **train.tags(),
        f"{ms.TAG_RESUME}.1": json.dumps({"from_epoch": 1, "changed": {"train.epochs": ["3", "5"], "train.lr": ["1", "2"]}}),
        f"{ms.TAG_RESUME}.2": json.dumps({"from_epoch": 5, "changed": {"train.epochs": ["3", "8"]}})})
    client.log_param(run.info.run_id, "train.epochs", "3")
    client.log_param(run.info.run_id, "train.lr", "1")
    client.set_terminated(run.info.run_id, "FINISHED")
    return {"evals": ids, "resumed": run.info.run_id}


def run_cli(capsys, store, *argv):
    rc = runs_cli.main(["--tracking-uri", store["uri"], *argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_sweep_table_means_and_excludes_non_results(store, capsys):
    rc, out, _ = run_cli(capsys, store, "--sweep", "demo", "--format", "csv")
    assert rc == 0
    lines = [l.split(",") for l in out.strip().splitlines()]
    assert lines[0][:3] == ["model.memory_len", "n_finished", "n_not_finished"]
    rows = {l[0]: l for l in lines[1:]}
    assert [l[0] for l in lines[1:]] == ["2", "0"]  # the sweep's declared row order
    h = lines[0]
    assert float(rows["2"][h.index("amota_mean")]) == pytest.approx(0.62)
    assert float(rows["2"][h.index("amota_std")]) == pytest.approx(0.028284, abs=1e-5)
    assert float(rows["0"][h.index("amota_mean")]) == pytest.approx(0.51)  # the failed 0.0 is not averaged
    assert rows["0"][h.index("n_not_finished")] == "1" and rows["2"][h.index("n_not_finished")] == "1"
    assert float(rows["0"][h.index("minade_k6_3s_mean")]) == pytest.approx(0.85)


def test_text_table_names_failed_and_dead_runs(store, capsys):
    rc, out, _ = run_cli(capsys, store, "--sweep", "demo")
    assert rc == 0
    assert "0.620 +- 0.028" in out
    assert f"{store['dead']}  dead" in out
    assert f"{store['failed']}  failed" in out
    assert "0.990" not in out


def test_list_shows_dead_running_and_live_runs(store, capsys):
    rc, out, _ = run_cli(capsys, store, "--format", "json")
    runs = {r["run_id"]: r for r in json.loads(out)}
    assert runs[store["dead"]]["mlflow_status"] == "RUNNING" and runs[store["dead"]]["status"] == "dead"
    assert runs[store["alive"]]["status"] == "running"
    assert runs[store["failed"]]["status"] == "failed"
    rc, out, _ = run_cli(capsys, store, "--status", "dead")
    assert store["dead"] in out and store["alive"] not in out


def test_filter_syntax_and_bad_filter(store, capsys):
    rc, out, _ = run_cli(capsys, store, "--filter", "params.`model.memory_len` = '2' and metrics.amota > 0.61", "--format", "json")
    assert rc == 0
    names = sorted(r["name"] for r in json.loads(out))
    assert names == ["m2-s1", "m2-s2-dead"]
    rc, _, err = run_cli(capsys, store, "--filter", "params.x === 'nope'")
    assert rc == 2 and "--filter" in err


def test_best_names_checkpoint_and_skips_dead(store, capsys):
    rc, out, _ = run_cli(capsys, store, "--sweep", "demo", "--best", "minade_k6_3s", "--format", "json")
    best = json.loads(out)
    assert rc == 0 and best["value"] == pytest.approx(0.40) and best["direction"] == "min"
    assert best["train_run_id"] == store["train"] and best["checkpoint"].endswith("last.pt")
    rc, out, _ = run_cli(capsys, store, "--sweep", "demo", "--best", "amota")
    assert "= 0.640" in out  # not the dead run's 0.99
    rc, _, err = run_cli(capsys, store, "--sweep", "nosuch")
    assert rc == 2 and "no sweep named 'nosuch'" in err


def test_group_by_any_key(store, capsys):
    rc, out, _ = run_cli(capsys, store, "--kind", "cell", "--group-by", "seed", "--metrics", "amota", "--format", "markdown")
    assert rc == 0
    assert "| seed | n | amota |" in out
    assert "| 0 | 2 | 0.550 +- 0.071 |" in out


def test_names_and_columns_carry_method_dataset_split_detector(store, capsys):
    assert SYNTH_GT.name(["seed=1", "paths.root=/x", "logger.heartbeat_s=5", "detector=gt", "+model.dim=8"],
                         origin="ckpt=1a2b3c4d") == "eval streammotp synth/synth_val gt multi_step ckpt=1a2b3c4d seed=1 model.dim=8"
    rc, out, _ = run_cli(capsys, store, "--kind", "eval", "--format", "csv")
    assert rc == 0
    lines = out.strip().splitlines()
    header = lines[0].split(",")
    rows = {r[0]: dict(zip(header, r)) for r in (line.split(",") for line in lines[1:])}
    kalman = rows[store["evals"][4]]
    assert kalman["name"] == "eval kalman mini/mini_val megvii multi_step"
    assert (kalman["method"], kalman["dataset"], kalman["split"], kalman["setting"], kalman["detector"],
            kalman["classes"], kalman["tp_recall"]) == ("kalman", "mini", "mini_val", "multi_step", "megvii", "vehicle", "0.6")
    assert rows[store["evals"][0]]["name"] != rows[store["evals"][1]]["name"]  # the seed tells them apart


def test_best_refuses_mixed_candidates_unless_narrowed_or_all(store, capsys):
    rc, _, err = run_cli(capsys, store, "--kind", "eval", "--best", "amota")
    assert rc == 2
    assert "spans 3 (dataset, split, setting, detector) combinations" in err
    assert "dataset=synth split=synth_val setting=multi_step detector=gt (3 runs)" in err and "--all" in err
    assert "e.g. --where dataset=synth" in err
    rc, out, _ = run_cli(capsys, store, "--best", "amota", "--where", "dataset=synth", "--where", "detector=gt",
                         "--format", "json")
    best = json.loads(out)
    assert rc == 0 and best["run_id"] == store["evals"][1] and best["dataset"] == "synth" and best["classes"] == "vehicle"
    rc, out, _ = run_cli(capsys, store, "--kind", "eval", "--best", "amota", "--all", "--format", "json")
    assert rc == 0 and json.loads(out)["run_id"] == store["evals"][4]


def test_group_by_refuses_a_row_mixing_trackers(store, capsys):
    rc, _, err = run_cli(capsys, store, "--group-by", "eval.max_age", "--where", "detector=gt")
    assert rc == 2 and "--group-by row eval.max_age=3 spans 2 (method, dataset, split, setting, detector)" in err
    assert "e.g. --where method=streammotp" in err
    rc, _, err = run_cli(capsys, store, "--group-by", "method", "--where", "detector=gt", "--metrics", "amota")
    assert rc == 2 and "split=synth_train" in err  # the training run's validation metrics are not an eval's
    rc, out, _ = run_cli(capsys, store, "--group-by", "method", "--where", "detector=gt", "--metrics", "amota",
                         "--kind", "eval")
    assert rc == 0
    assert out.startswith("on dataset=synth split=synth_val setting=multi_step detector=gt classes=vehicle tp_recall=none\n")
    assert "0.620 +- 0.014" in out


def test_unknown_keys_are_refused_with_the_known_ones(store, capsys):
    rc, _, err = run_cli(capsys, store, "--kind", "eval", "--group-by", "model.dimm")
    assert rc == 2 and "no run here has 'model.dimm' (did you mean model.dim" in err
    assert "known: method, dataset, split, setting, detector, classes, tp_recall, eval.max_age" in err
    rc, _, err = run_cli(capsys, store, "--metrics", "foo")
    assert rc == 2 and "--metrics: no run here has 'foo'" in err and "known: amota, minade_k6_3s" in err
    rc, _, err = run_cli(capsys, store, "--best", "amotaa", "--all")
    assert rc == 2 and "did you mean amota" in err
    rc, _, err = run_cli(capsys, store, "--where", "datset=synth")
    assert rc == 2 and "--where: no run here has 'datset'" in err


def test_a_resumed_runs_edits_show_as_its_params(store, capsys):
    rc, out, _ = run_cli(capsys, store, "--kind", "train", "--format", "json")
    run = next(r for r in json.loads(out) if r["run_id"] == store["resumed"])
    assert run["params"]["train.epochs"] == "8" and run["params"]["train.lr"] == "1"  # the newest resume is the state
    assert run["changed"] == {"train.epochs": ["3", "8"]}
    rc, out, _ = run_cli(capsys, store, "--kind", "train")
    assert "train.epochs=8" in out and "resumed_with" in out
    rc, out, _ = run_cli(capsys, store, "--kind", "train", "--where", "train.epochs=8", "--format", "json")
    assert [r["run_id"] for r in json.loads(out)] == [store["resumed"]]


def test_outside_a_project_refuses_and_creates_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.delenv("STREAMMOTP_HOME", raising=False)
    monkeypatch.chdir(tmp_path)
    assert runs_cli.main([]) == 2
    err = capsys.readouterr().err
    assert f"no MLflow store at {tmp_path / 'mlflow.db'}" in err
    assert list(tmp_path.iterdir()) == []


def test_scope_line_states_what_the_table_values_computed_on():
    """A failed cell carries no identity tags (it never scored): the title's scope comes from the finished runs."""
    from streammotp.engine import mlflow_store as ms
    from streammotp.experiments.history import RunRecord
    from streammotp.experiments.selection import scope_line

    def run(status: str, **tags: str) -> RunRecord:
        return RunRecord(run_id=status, experiment="e", name=status, status=status, mlflow_status=status.upper(),
                         start_time=None, end_time=None, tags=tags)

    done = run("finished", **{ms.TAG_DATASET: "synth", ms.TAG_SPLIT: "synth_val"})
    assert scope_line([done, run("failed")]) == "dataset=synth split=synth_val"
    assert scope_line([run("failed", **{ms.TAG_DATASET: "synth"})]) == "dataset=synth"
