"""The BEV figure as a paper figure: file types and widths, a legend of what is drawn, outside the data,
track colours apart from the colours that carry meaning, ego-centred axes, histories without id-switch
jumps; and which run's files ``motp-viz --run`` draws (real MLflow store in tmp_path)."""

import json
import re
from dataclasses import replace

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from matplotlib.text import Text

from data_fixtures import TINY_VERSION, tiny_dataroot, tiny_gt_det  # noqa: F401
from streammotp.data.tables import read_dataroot
from streammotp.nusc.classes import TRACKING_CLASSES
from streammotp.nusc.geometry import yaw_to_quaternion
from streammotp.viz import bev, cli
from streammotp.viz.inputs import load_boxes, load_predictions

SCENE = "scene-0001"
SWITCH_AT = 3  # the id "switch" follows a car up to frame 2, then a box 45 m away


@pytest.fixture(scope="module")
def tiny_files(tiny_dataroot, tmp_path_factory):  # noqa: F811
    """Tracks = the GT of scene-0001 (ids = instances) plus one id that switches objects; K=3 modes per
    agent (the first the most probable)."""
    root = read_dataroot(tiny_dataroot, TINY_VERSION)
    scene = root.scenes[root.scene_by_name()[SCENE]]
    results, preds = {}, {}
    for f, token in enumerate(scene.sample_tokens):
        boxes, agents = [], []
        for a in np.flatnonzero(scene.ann_frame == f):
            inst = int(scene.ann_inst[a])
            boxes.append((f"t{inst}", TRACKING_CLASSES[int(scene.instance_cls[inst])], scene.ann_xyz[a].tolist()))
        boxes.append(("switch", "car", [10.0 + 2.0 * f, 0.0, 1.0] if f < SWITCH_AT else [-30.0, 20.0, 1.0]))
        results[token] = [{"sample_token": token, "translation": xyz, "size": [1.9, 4.5, 1.6],
                           "rotation": yaw_to_quaternion(0.0).tolist(), "velocity": [0.0, 0.0], "tracking_id": tid,
                           "tracking_name": name, "tracking_score": 0.9} for tid, name, xyz in boxes]
        for tid, name, xyz in boxes:
            steps = np.arange(1, 7)[:, None] * np.array([[2.0, 0.0]])
            modes = [np.asarray(xyz[:2]) + steps * s for s in (1.0, 0.5, 1.5)]
            agents.append({"tracking_id": tid, "tracking_name": name, "tracking_score": 0.9, "translation": xyz,
                           "modes": [m.tolist() for m in modes], "probs": [0.6, 0.2, 0.2]})
        preds[token] = agents
    out = tmp_path_factory.mktemp("viz_figures")
    (out / "tracking_results.json").write_text(json.dumps({"meta": {}, "results": results}))
    (out / "predictions.json").write_text(json.dumps({"meta": {"dt": 0.5, "horizon": 6, "k": 3}, "results": preds}))
    tracks = load_boxes(out / "tracking_results.json", scene.sample_tokens)
    return {"dir": out, "scene": scene, "tracks": tracks,
            "preds": load_predictions(out / "predictions.json", scene.sample_tokens)}


def _pdf_width_pt(path) -> float:
    box = re.search(rb"/MediaBox \[ *0 0 ([0-9.]+) ", open(path, "rb").read())
    assert box, f"{path}: no page size"
    return float(box.group(1))


def _labels(fig) -> list[str]:
    [leg] = fig.legends
    return [t.get_text() for t in leg.get_texts()]


def test_writes_pdf_svg_png_at_paper_widths(tiny_dataroot, tiny_files, tmp_path, capsys):  # noqa: F811
    from PIL import Image

    base = ["--dataroot", str(tiny_dataroot), "--version", TINY_VERSION, "--scene", SCENE, "--frames", "4",
            "--results", str(tiny_files["dir"] / "tracking_results.json"),
            "--predictions", str(tiny_files["dir"] / "predictions.json")]
    assert cli.main([*base, "--out", str(tmp_path / "one")]) == 0
    stem = tmp_path / "one" / f"{SCENE}_f004"
    assert capsys.readouterr().out.split() == [f"{stem}.{ext}" for ext in ("png", "pdf", "svg")]
    assert Image.open(f"{stem}.png").size[0] == round(3.5 * 300)
    assert Image.open(f"{stem}.png").info["dpi"][0] == pytest.approx(300, abs=0.5)
    assert open(f"{stem}.pdf", "rb").read(5) == b"%PDF-"
    assert _pdf_width_pt(f"{stem}.pdf") == pytest.approx(3.5 * 72)
    svg = open(f"{stem}.svg").read()
    assert 'width="252pt"' in svg and ">GT future</text>" in svg.replace("\n", "")  # text kept as text

    assert cli.main([*base, "--width", "two", "--formats", "pdf", "--out", str(tmp_path / "two")]) == 0
    assert [p.name for p in (tmp_path / "two").iterdir()] == [f"{SCENE}_f004.pdf"]
    assert _pdf_width_pt(tmp_path / "two" / f"{SCENE}_f004.pdf") == pytest.approx(7.16 * 72)
    capsys.readouterr()
    for bad, word in ((["--width", "wide"], "figure width 'wide'"), (["--formats", "png,jpg"], "choose among")):
        assert cli.main([*base, *bad, "--out", str(tmp_path / "bad")]) == 2
        err = capsys.readouterr().err
        assert word in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "bad").exists()


def test_legend_lists_only_what_is_drawn_outside_the_data(tiny_files, tiny_gt_det):  # noqa: F811
    sc, tracks, preds = tiny_files["scene"], tiny_files["tracks"], tiny_files["preds"]
    fig = bev.render_frame(sc, 4, tracks=tracks, predictions=preds)
    assert _labels(fig) == ["GT boxes", "tracks (colour = id)", "track history", "other predicted modes",
                            "most probable mode", "GT future", "ego"]
    fig.canvas.draw()
    [ax], [leg] = fig.axes, fig.legends
    assert not ax.get_window_extent().overlaps(leg.get_window_extent()), "the legend sits on the data"
    texts = [t for t in fig.findobj(Text) if t.get_visible() and t.get_text()]
    assert texts and min(t.get_fontsize() for t in texts) >= 7

    dets = load_boxes(tiny_gt_det, sc.sample_tokens, tracking=False)
    assert "detections" in _labels(bev.render_frame(sc, 4, tracks=tracks, detections=dets))
    one_mode = {t: replace(p, modes=p.modes[:, :1], probs=p.probs[:, :1]) for t, p in preds.items()}
    labels = _labels(bev.render_frame(sc, 4, tracks=tracks, predictions=one_mode))
    assert "most probable mode" in labels and "other predicted modes" not in labels  # K = 1
    only = bev.render_frame(sc, 0, tracks=tracks, style=bev.BevStyle(show_gt_boxes=False))
    assert _labels(only) == ["tracks (colour = id)", "ego"]  # frame 0: no history yet


def test_track_colours_avoid_the_meaning_colours(tiny_files, tiny_gt_det):  # noqa: F811
    sc = tiny_files["scene"]
    dets = load_boxes(tiny_gt_det, sc.sample_tokens, tracking=False)
    fig = bev.render_frame(sc, 4, tracks=tiny_files["tracks"], predictions=tiny_files["preds"], detections=dets)
    [ax] = fig.axes
    drawn: dict[str, set] = {}
    for artist in [*ax.lines, *ax.collections]:
        colour = artist.get_color() if hasattr(artist, "get_xydata") else artist.get_edgecolor()[0]
        drawn.setdefault(artist.get_gid(), set()).add(to_rgb(colour))
    assert {"gt", "detection", "track", "history", "mode", "best_mode", "gt_future", "ego"} <= set(drawn)
    meaning = set().union(*(drawn[g] for g in ("gt", "detection", "mode", "best_mode", "gt_future", "ego")))
    for tid_colour in [*drawn["track"], *drawn["history"], *(to_rgb(bev.track_colour(f"id{i}")) for i in range(300))]:
        c = np.asarray(tid_colour)
        assert c.max() - c.min() > 0.2, f"track colour {c} is a grey"
        assert min(np.linalg.norm(c - np.asarray(m)) for m in meaning) > 0.25, f"track colour {c} reads as a meaning"


def test_axes_hold_the_ego_at_the_centre(tiny_files):
    sc, tracks = tiny_files["scene"], tiny_files["tracks"]
    token = sc.sample_tokens[4]
    ego = sc.ego[4]
    assert np.hypot(*ego[:2]) > 3  # the tiny scene's ego pose is away from the global origin
    fig = bev.render_frame(sc, 4, tracks=tracks, style=bev.BevStyle(view_m=25.0))
    [ax] = fig.axes
    assert ax.get_xlim() == (-25.0, 25.0) and ax.get_ylim() == (-25.0, 25.0)
    [ego_box] = [line for line in ax.lines if line.get_gid() == "ego"]
    assert np.allclose(ego_box.get_xydata()[:4].mean(0), 0.0)
    centres = sorted(map(tuple, np.round([ln.get_xydata()[:4].mean(0) for ln in ax.lines if ln.get_gid() == "track"], 6)))
    want = sorted(map(tuple, np.round(tracks[token].xyz[:, :2] - ego[:2], 6)))
    assert centres == want


def test_history_does_not_jump_across_an_id_switch(tiny_files):
    sc, tracks = tiny_files["scene"], tiny_files["tracks"]
    ax = bev.render_frame(sc, 5, tracks=tracks).axes[0]
    tails = [line.get_xydata() for line in ax.lines if line.get_gid() == "history"]
    steps = np.concatenate([np.hypot(*np.diff(t, axis=0).T) for t in tails])
    assert steps.max() < bev.MAX_HISTORY_SPEED_MPS * 0.5
    origin = sc.ego[5][:2]
    switched = [t for t in tails if np.allclose(t[-1], np.array([-30.0, 20.0]) - origin)]
    assert len(switched) == 1 and len(switched[0]) == 5 - SWITCH_AT + 1  # only the part after the switch


def test_run_takes_the_latest_finished_eval_else_the_training_submissions(tiny_dataroot, tiny_files, tmp_path,  # noqa: F811
                                                                           monkeypatch, capsys):
    from streammotp.engine import mlflow_store as ms

    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # the store is --root's, never one in the working directory
    store = ms.resolve_store(tmp_path)
    client = ms.connect(store)
    exp = ms.experiment_id(client, store, "viz")
    results = tiny_files["dir"] / "tracking_results.json"

    def run(tags, artifact_dir, status, end_ms=None):
        r = client.create_run(exp, tags=tags)
        client.log_param(r.info.run_id, "data.dataroot", str(tiny_dataroot))
        client.log_param(r.info.run_id, "data.version", TINY_VERSION)
        if artifact_dir:
            client.log_artifact(r.info.run_id, str(results), artifact_dir)
        if status != "RUNNING":
            client.set_terminated(r.info.run_id, status, end_time=end_ms)
        return r.info.run_id

    def picked(run_id):
        args = cli.build_parser().parse_args(["--run", run_id, "--root", str(tmp_path), "--out", str(tmp_path / "f")])
        cli.files_of_run(args)
        assert args.dataroot == str(tiny_dataroot) and args.version == TINY_VERSION
        return args.results

    train = run({ms.TAG_KIND: "train"}, "submissions/val", "FINISHED")
    assert f".run-{train}" in picked(train), "no eval run yet: the training run's own submissions"
    on = {ms.TAG_KIND: "eval", ms.TAG_TRAIN_RUN: train}
    old = run(on, "results", "FINISHED", end_ms=1_000)
    new = run(on, "results", "FINISHED", end_ms=2_000)
    run(on, "results", "FAILED", end_ms=3_000)
    run(on, "results", "RUNNING")
    assert f".run-{new}" in picked(train) and old != new

    bare = run({ms.TAG_KIND: "train"}, None, "FINISHED")
    assert cli.main(["--run", bare, "--root", str(tmp_path), "--out", str(tmp_path / "f")]) == 2
    assert f"motp-eval ckpt={bare}" in capsys.readouterr().err
    assert not any(elsewhere.iterdir())
