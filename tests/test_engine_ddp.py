"""Single-node DDP (launch/ddp.sh) with 2 real CPU processes (gloo): ranks stay identical, only rank 0
logs and checkpoints, per-rank sampler state is saved, a resume continues with the same world size, and
no process of the run listens on anything but loopback (read from /proc/net/tcp and /proc/net/tcp6)."""

from __future__ import annotations

import ipaddress
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from data_fixtures import tiny_dataroot, tiny_gt_det  # noqa: F401
from streammotp.engine import checkpoint as ck
from test_train_resume import _env, _overrides

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[1]


def _ddp(args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(REPO / "launch" / "ddp.sh"), "2", *args], capture_output=True, text=True,
                          env=_env(PYTHON=sys.executable), timeout=300, cwd=REPO)


def _tree(root: int) -> set[int]:
    """``root`` and every process descending from it."""
    parent = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    parent[int(entry)] = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                pass
    tree, grew = {root}, True
    while grew:
        more = {p for p, pp in parent.items() if pp in tree} - tree
        tree |= more
        grew = bool(more)
    return tree


def _address(hex_addr: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address:
    raw = bytes.fromhex(hex_addr)
    words = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))  # /proc/net/tcp*: 32-bit words, host order
    return ipaddress.ip_address(words)


def _listening(pids: set[int]) -> set[str]:
    """'address:port' of every TCP socket in LISTEN state that one of ``pids`` holds."""
    inodes = set()
    for pid in pids:
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
                if link.startswith("socket:["):
                    inodes.add(link[8:-1])
        except OSError:
            pass
    out = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as f:
            for line in f.readlines()[1:]:
                cols = line.split()
                if cols[3] == "0A" and cols[9] in inodes:  # 0A: TCP_LISTEN
                    addr, port = cols[1].split(":")
                    out.add(f"{_address(addr)}:{int(port, 16)}")
    return out


def _is_loopback(listen: str) -> bool:
    ip = ipaddress.ip_address(listen.rsplit(":", 1)[0])
    mapped = getattr(ip, "ipv4_mapped", None)
    return ip.is_loopback or (mapped is not None and mapped.is_loopback)


def _ddp_watching_sockets(args: list[str]) -> tuple[subprocess.CompletedProcess, set[str], int]:
    """``_ddp`` while every listening socket of its process tree is recorded: (result, sockets, most processes)."""
    proc = subprocess.Popen(["bash", str(REPO / "launch" / "ddp.sh"), "2", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=_env(PYTHON=sys.executable), cwd=REPO,
                            start_new_session=True)
    seen: set[str] = set()
    most, tick = 0, 0
    deadline = time.monotonic() + 300
    while proc.poll() is None and time.monotonic() < deadline:
        if tick % 5 == 0:  # new ranks appear rarely; their sockets are read every tick
            pids = _tree(proc.pid)
            most = max(most, len(pids))
        seen |= _listening(pids)
        tick += 1
        time.sleep(0.2)  # a rendezvous store listens for the whole run: a slow watch sees it
    if proc.poll() is None:  # stuck: the ranks' stacks to stderr (engine.spawn), then end the whole session
        for pid in _tree(proc.pid) - {proc.pid}:
            try:
                os.kill(pid, signal.SIGUSR1)
            except ProcessLookupError:
                pass
        time.sleep(2)
        os.killpg(proc.pid, signal.SIGKILL)  # the ranks hold the pipes too, not just the launcher
    out, err = proc.communicate(timeout=60)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err), seen, most


def test_ddp_two_ranks_identical_and_resume_keeps_world_size(tmp_path, tiny_dataroot, tiny_gt_det,  # noqa: F811
                                                             in_process):
    from streammotp.engine import mlflow_store as ms

    args = _overrides(tmp_path, tiny_dataroot, tiny_gt_det, "ddp", epochs=2) + ["train.batch_size=1"]
    res, listening, processes = _ddp_watching_sockets(args)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-12000:]
    assert processes >= 3, "the watch never saw the launcher and its two ranks"
    assert all(_is_loopback(s) for s in listening), f"a single-node DDP run listens beyond loopback: {sorted(listening)}"
    run_dir = tmp_path / "runs" / "ddp"
    state = ck.load(run_dir / ck.LAST)
    assert state["world_size"] == 2 and state["epoch"] == 2
    assert state["ddp_max_param_diff"] == 0.0, "ranks trained different parameters"
    ranks = state["sampler"]
    assert [r["rank"] for r in ranks] == [0, 1] and all(r["world_size"] == 2 for r in ranks)
    # 4 training windows, 2 ranks x batch 1 -> 2 steps per epoch on each rank
    assert state["step"] == 4
    client = ms.connect(ms.resolve_store(tmp_path))
    runs = client.search_runs([e.experiment_id for e in client.search_experiments()],
                              filter_string="tags.`mlflow.runName` = 'ddp'")
    assert len(runs) == 1, "only rank 0 may create an MLflow run"
    assert runs[0].data.params["train.batch_size"] == "1"
    # one process cannot resume a 2-process run: its per-rank sampler state would not apply
    with pytest.raises(ck.CheckpointError, match="written by a run of 2 processes"):
        in_process([f"resume={run_dir}", f"paths.root={tmp_path}"])
    # the same world size resumes the same MLflow run, continuing the steps
    in_repo = sorted((REPO / "runs").glob("*/*"))
    more = _ddp([f"resume={run_dir}", f"paths.root={tmp_path}", "train.epochs=3", "train.progress=false"])
    assert more.returncode == 0, more.stdout[-3000:] + more.stderr[-6000:]
    state = ck.load(run_dir / ck.LAST)
    assert state["epoch"] == 3 and state["step"] == 6 and state["ddp_max_param_diff"] == 0.0
    assert [m.step for m in client.get_metric_history(runs[0].info.run_id, "loss")] == [1, 2, 3]
    # the resumed launch pins its own folder under paths.root, not under the repository; that folder goes once
    # the resume continues in the run folder, where its log goes on (hydra_app.leave_output_dir)
    assert sorted((REPO / "runs").glob("*/*")) == in_repo, "launch/ddp.sh must honour paths.root"
    assert not list((tmp_path / "runs").glob("*/ddp-*")), "the resumed launch's own folder stayed behind"
    assert "resuming from" in (run_dir / "train.log").read_text()
