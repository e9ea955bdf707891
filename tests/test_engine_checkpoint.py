"""Checkpoint files: atomic, weights_only-loadable, torn/corrupt files detected, previous one used."""

from __future__ import annotations

import logging
import os

import pytest
import torch

from streammotp.engine import checkpoint as ck


def _state(epoch: int) -> dict:
    return {"format_version": ck.FORMAT_VERSION, "model": {"w": torch.full((4,), float(epoch))}, "epoch": epoch,
            "step": 10 * epoch, "config": {"seed": 0, "train": {"betas": [0.9, 0.99]}, "x": None},
            "rng": ck.rng_state()}


def test_roundtrip_is_weights_only_and_keeps_previous(tmp_path):
    ck.save_last(_state(1), tmp_path)
    ck.save_last(_state(2), tmp_path)
    state, path = ck.load_latest(tmp_path)
    assert path.name == ck.LAST and state["epoch"] == 2
    assert ck.load(tmp_path / ck.PREVIOUS)["epoch"] == 1
    assert not list(tmp_path.glob("*.tmp")), "temp files left behind"
    torch.load(tmp_path / ck.LAST, weights_only=True)  # plain types and tensors only


@pytest.mark.parametrize("damage", ["truncate", "flip", "empty"])
def test_torn_checkpoint_detected_and_previous_used(tmp_path, damage, caplog):
    ck.save_last(_state(1), tmp_path)
    ck.save_last(_state(2), tmp_path)
    last = tmp_path / ck.LAST
    blob = bytearray(last.read_bytes())
    if damage == "truncate":
        blob = blob[: len(blob) * 2 // 3]
    elif damage == "flip":
        blob[len(blob) // 2] ^= 0xFF
    else:
        blob = bytearray()
    last.write_bytes(bytes(blob))
    with pytest.raises(ck.CheckpointError, match=str(last)):
        ck.load(last)
    with caplog.at_level(logging.ERROR):
        state, path = ck.load_latest(tmp_path)
    assert path.name == ck.PREVIOUS and state["epoch"] == 1
    assert str(last) in caplog.text


def test_no_usable_checkpoint_is_a_clear_error(tmp_path):
    (tmp_path / ck.LAST).write_bytes(b"garbage")
    with pytest.raises(ck.CheckpointError, match="no usable checkpoint"):
        ck.load_latest(tmp_path)


def test_rng_state_restores_streams(tmp_path):
    import random

    import numpy as np

    torch.manual_seed(3)
    saved = ck.rng_state()
    a = (torch.rand(3), np.random.rand(3), random.random())
    ck.save_atomic({**_state(1), "rng": saved}, tmp_path / "x.pt")
    ck.set_rng_state(ck.load(tmp_path / "x.pt")["rng"])
    b = (torch.rand(3), np.random.rand(3), random.random())
    assert torch.equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]


def test_resolve_checkpoint_paths(tmp_path):
    ck.save_last(_state(1), tmp_path)
    assert ck.resolve_checkpoint(tmp_path) == (tmp_path / ck.LAST).resolve()
    assert ck.resolve_checkpoint(tmp_path / ck.LAST) == (tmp_path / ck.LAST).resolve()
    with pytest.raises(ck.CheckpointError, match="holds no best.pt"):
        ck.resolve_checkpoint(tmp_path, which="best")
    with pytest.raises(ck.CheckpointError, match="does not exist"):
        ck.resolve_checkpoint(tmp_path / "nope" / "last.pt")


def test_run_folder_is_claimed_once(tmp_path):
    from streammotp.engine.rundir import MARKER, RunDirTaken, claim_run_dir

    run = claim_run_dir(tmp_path / "runs" / "a")
    assert (run / MARKER).read_text().startswith(f"pid {os.getpid()} ")
    with pytest.raises(RunDirTaken, match=r"runs/a already holds another training run \(pid "):
        claim_run_dir(tmp_path / "runs" / "a")
    claim_run_dir(tmp_path / "runs" / "b")


def test_run_folder_of_a_gone_claimant_without_checkpoint_is_claimed_again(tmp_path):
    """A requeued job whose first attempt died before any checkpoint restarts in its own folder; once a
    checkpoint exists the folder stays refused (only resume= continues it)."""
    import socket
    import subprocess
    import sys

    from streammotp.engine.rundir import MARKER, RunDirTaken, claim_run_dir

    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    run = tmp_path / "run"
    run.mkdir()
    (run / MARKER).write_text(f"pid {gone.stdout.strip()} on {socket.gethostname()} at 2026-01-01 00:00:00\n")
    claim_run_dir(run)
    assert (run / MARKER).read_text().startswith(f"pid {os.getpid()} ")
    (run / MARKER).write_text(f"pid {gone.stdout.strip()} on {socket.gethostname()} at 2026-01-01 00:00:00\n")
    (run / "last.pt").write_bytes(b"x")
    with pytest.raises(RunDirTaken):
        claim_run_dir(run)


def test_resume_claim_is_taken_over_only_from_a_gone_holder(tmp_path):
    """A resume claims its folder like a fresh run; the claim passes on when its holder is gone (a dead pid
    on this host, or a heartbeat older than STALE_S from another host), never while it runs."""
    import socket
    import subprocess
    import sys
    import time

    from streammotp.engine.rundir import MARKER, STALE_S, RunDirTaken, claim_run_dir, release_run_dir

    run = tmp_path / "run"
    run.mkdir()
    (run / "last.pt").write_bytes(b"x")
    marker = run / MARKER
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    marker.write_text(f"pid {gone.stdout.strip()} on {socket.gethostname()} at 2026-01-01 00:00:00\n")
    with pytest.raises(RunDirTaken, match="already holds another training run"):
        claim_run_dir(run)  # a fresh run never takes a folder with checkpoints
    claim_run_dir(run, resume=True)  # a SIGKILLed run's folder: resumed
    assert marker.read_text().startswith(f"pid {os.getpid()} ")
    with pytest.raises(RunDirTaken, match=r"is being written by another training run \(pid \d+ .*only one process"):
        claim_run_dir(run, resume=True)  # the holder is alive (this process)
    release_run_dir(run)
    assert not marker.exists()
    claim_run_dir(run, resume=True)
    release_run_dir(run)

    marker.write_text("pid 1 on some-other-host at 2026-01-01 00:00:00\n")  # a job on another node, heartbeat fresh
    with pytest.raises(RunDirTaken, match="some-other-host"):
        claim_run_dir(run, resume=True)
    old = time.time() - STALE_S - 5
    os.utime(marker, (old, old))  # its heartbeat stopped: a requeued job takes over
    claim_run_dir(run, resume=True)
    release_run_dir(run)


def test_a_held_claim_keeps_its_heartbeat(tmp_path):
    import time

    from streammotp.engine.rundir import MARKER, claim_run_dir, release_run_dir

    run = claim_run_dir(tmp_path / "run", heartbeat_s=0.05)
    old = time.time() - 1000
    os.utime(run / MARKER, (old, old))
    deadline = time.monotonic() + 10
    while (run / MARKER).stat().st_mtime < time.time() - 100 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert (run / MARKER).stat().st_mtime > time.time() - 100, "the holder did not refresh its claim"
    release_run_dir(run)
