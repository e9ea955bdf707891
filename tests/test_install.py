"""A non-editable install works from a folder outside the clone: the wheel carries conf/ and sweeps/
inside the package (pyproject.toml's package-dir), and the commands compose their configs from there."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from setuptools import find_packages

REPO = Path(__file__).resolve().parents[1]


def test_every_source_package_is_in_the_wheel():
    """pyproject.toml lists the packages by hand (package-dir maps conf/ and sweeps/ into the package, which
    automatic discovery cannot): a new sub-package of src/ missing there would be left out of the wheel."""
    listed = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    assert sorted(listed) == sorted([*find_packages(REPO / "src"), "streammotp.conf", "streammotp.sweeps"])


def _run(args: list[str], cwd: Path, env: dict) -> str:
    done = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"{args}: exit {done.returncode}\n{done.stdout}\n{done.stderr}"
    return done.stdout


@pytest.mark.slow  # builds a wheel and starts five interpreters
def test_wheel_install_composes_configs_and_finds_sweeps_outside_the_clone(tmp_path):
    src = tmp_path / "clone"  # a copy, so the build leaves nothing in the working tree
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "build")
    for name in ("src", "conf", "sweeps"):
        shutil.copytree(REPO / name, src / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, src / name)
    # --no-deps everywhere: pip never resolves torch or any other pinned dependency (the venv holds them).
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(tmp_path / "dist"),
          str(src)], tmp_path, dict(os.environ))
    wheel = next((tmp_path / "dist").glob("streammotp-*.whl"))
    site = tmp_path / "site"
    _run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "-q", "--target", str(site), str(wheel)],
         tmp_path, dict(os.environ))
    shutil.rmtree(src)  # nothing of the clone is left to fall back on
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site), "STREAMMOTP_HOME": str(elsewhere), "HYDRA_FULL_ERROR": "1"}

    where = json.loads(_run([sys.executable, "-c", (
        "import json, streammotp; from streammotp.resources import conf_dir, sweeps_dir;"
        "print(json.dumps([streammotp.__file__, str(conf_dir()), str(sweeps_dir())]))")], elsewhere, env))
    assert all(Path(p).is_relative_to(site) for p in where), where

    job = _run([str(site / "bin" / "motp-train"), "--cfg", "job", "model.dim=48"], elsewhere, env)
    assert "dim: 48" in job and "tracklets:" in job
    demo = json.loads(_run([sys.executable, "-c", (
        "import json; from omegaconf import OmegaConf; from streammotp.demo import _compose;"
        "cfg, demo = _compose([]); print(json.dumps([cfg.model.dim, cfg.train.name, int(demo.synth_workers),"
        "str(cfg.paths.root)]))")], elsewhere, env))
    assert demo == [64, "demo", 2, str(elsewhere)]
    sweep = json.loads(_run([sys.executable, "-c", (
        "import json; from streammotp.experiments import spec; s = spec.load('ablation');"
        "print(json.dumps([s.name, s.scales['small'].base, list(s.scales['small'].overrides)]))")], elsewhere, env))
    assert sweep[:2] == ["ablation", "small"] and sweep[2], sweep
    help_text = _run([str(site / "bin" / "motp-data"), "synth", "--help"], elsewhere, env)
    assert "out=???" in help_text or "out: ???" in help_text, help_text
