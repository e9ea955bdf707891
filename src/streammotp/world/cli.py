"""`motp-data synth out=DIR [overrides]`: write the synthetic town as a nuScenes-format dataroot plus
one detection JSON per detector profile (``DIR/detections/<profile>.json``).

Config: ``conf/data_synth.yaml`` (app) + ``conf/synth/default.yaml`` (the world); detector profiles are
``conf/detector/<name>.yaml`` (their ``profile`` key), picked by ``synth.detectors=[...]``.

A folder that already holds nuScenes tables or detection files (a real dataroot has the same default
version name) is refused unless ``force=true``; every file is written under ``out``.
"""

from __future__ import annotations

import re
import sys
import time
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from streammotp.cli_errors import ConfigError
from streammotp.world.config import SynthConfig
from streammotp.world.profile import DetectorProfile
from streammotp.world.writer import TABLES

_PLAIN_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")  # a single path component, not '.', '..' or hidden

def compose(argv: list[str]) -> DictConfig:
    from streammotp.hydra_app import compose as compose_conf

    return compose_conf("data_synth", argv, job_name="motp-data-synth")


def load_profiles(names: tuple[str, ...]) -> dict[str, DetectorProfile]:
    """The ``profile`` block of ``conf/detector/<name>.yaml`` for each name."""
    from streammotp.world.detect import load_profile

    try:
        return {name: load_profile(name) for name in names}
    except ValueError as e:
        raise ConfigError(f"synth.detectors: {e}") from None


def existing_data(out: Path) -> list[Path]:
    """The nuScenes tables (in ``out`` or a folder of it) and detection files already in ``out``."""
    tables = {f"{name}.json" for name in TABLES}
    found = [p for pattern in ("*.json", "*/*.json") for p in sorted(out.glob(pattern)) if p.name in tables]
    return found + sorted(out.glob("detections/*.json"))


def unsafe_names(synth: SynthConfig) -> str | None:
    """Why a name that becomes a path under ``out`` (the version folder, a detection file) could leave it."""
    for what, name in [("synth.version", synth.version)] + [("synth.detectors", d) for d in synth.detectors]:
        if not _PLAIN_NAME.fullmatch(name):
            return f"{what}: {name!r} is not a plain file name (letters, digits, '_', '-', '.'; no '/', no leading '.')"
    return None


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "synth":
        argv = argv[1:]
    cfg = compose(argv)
    if OmegaConf.is_missing(cfg, "out"):
        print("motp-data synth: give the output dataroot, e.g. `motp-data synth out=data/synth`", file=sys.stderr)
        return 2
    from streammotp.world.synth import synthesize

    synth = SynthConfig.load(cfg.synth)
    bad = unsafe_names(synth)
    if bad:
        print(f"motp-data synth: {bad}", file=sys.stderr)
        return 2
    profiles = load_profiles(synth.detectors)
    out = Path(str(cfg.out)).expanduser().resolve()
    found = existing_data(out) if out.is_dir() else []
    if found and not cfg.force:
        print(f"motp-data synth: {out} already holds nuScenes data ({len(found)} table or detection files, e.g. "
              f"{found[0]}) that this would overwrite; give a new or empty folder, or force=true", file=sys.stderr)
        return 2
    if int(cfg.progress_every) < 0:
        print(f"motp-data synth: progress_every={cfg.progress_every}: expected >= 0 (0 = no progress lines off a "
              f"terminal)", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    summary = synthesize(synth, profiles, out, progress=bool(cfg.progress), workers=int(cfg.workers),
                         progress_every=int(cfg.progress_every))
    dets = ", ".join(f"{k}: {v}" for k, v in summary.detections.items())
    print(f"wrote {out} ({synth.version}): {summary.scenes} scenes, {summary.samples} samples, "
          f"{summary.annotations} annotations; detections {dets} [{time.perf_counter() - t0:.1f} s]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
