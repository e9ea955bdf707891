"""``motp-data ACTION key=value ...``: the first word picks the action.

- ``motp-data info dataroot=D version=V [detections=J] [splits_file=F] [format=json]`` (config ``conf/data_info.yaml``)
- ``motp-data synth out=DIR ...`` (the synthetic world: ``streammotp.world.cli``)
- ``motp-data detect dataroot=D version=V profile=P seed=S out=J [points=auto|known|unknown] [force=true]``
  (config ``conf/data_detect.yaml``): a detector profile applied to the GT of any dataroot
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from streammotp.cli_errors import InputError, report, take_debug_flag

ACTION_USAGE = {
    "info": "motp-data info dataroot=D version=V [detections=J] [splits_file=F] [format=json|text]",
    "synth": "motp-data synth out=DIR [key=value ...]",
    "detect": "motp-data detect dataroot=D version=V profile=NAME seed=S out=J [points=auto|known|unknown] [force=true]",
}
ACTION_CONFIGS = {"info": "data_info", "synth": "data_synth", "detect": "data_detect"}
USAGE = "usage: " + "\n       ".join(ACTION_USAGE.values())
HELP_FLAGS = ("-h", "--help")


def _compose(name: str, overrides: list[str]):
    from streammotp.hydra_app import compose

    return compose(name, overrides)


def _missing(cfg, keys: tuple[str, ...], action: str) -> bool:
    """Whether a required key is unset (said on stderr with the usage)."""
    from omegaconf import OmegaConf

    missing = [k for k in keys if OmegaConf.is_missing(cfg, k)]
    if missing:
        print(f"motp-data {action}: missing {' and '.join(missing)}=...\n{USAGE}", file=sys.stderr)
    return bool(missing)


def info(argv: list[str]) -> int:
    from .info import format_text, summarize

    cfg = _compose("data_info", argv)
    if _missing(cfg, ("dataroot", "version"), "info"):
        return 2
    if cfg.format not in ("json", "text"):
        print(f"motp-data info: format must be json or text, got {cfg.format!r}", file=sys.stderr)
        return 2
    summary = summarize(cfg.dataroot, cfg.version, cfg.detections, cfg.splits_file)
    if cfg.format == "json":
        keys = ["scenes", "samples", "annotations"] + (["detections"] if cfg.detections else [])
        print(json.dumps({k: summary[k] for k in keys}))
    else:
        print(format_text(summary, cfg.dataroot, cfg.version))
    return 0


def _synth(argv: list[str]) -> int:
    from streammotp.world.cli import main as synth_main

    return synth_main(argv)


def detect(argv: list[str]) -> int:
    import time

    from streammotp.world.detect import detect_dataroot, load_profile, read_frames, resolve_points
    from streammotp.world.detections import write_detections

    cfg = _compose("data_detect", argv)
    if _missing(cfg, ("dataroot", "out"), "detect"):
        return 2
    out = Path(str(cfg.out)).expanduser()
    if out.exists() and not cfg.force:
        print(f"motp-data detect: {out} exists; pass force=true to overwrite it", file=sys.stderr)
        return 2
    try:
        profile = load_profile(str(cfg.profile))
        t0 = time.perf_counter()
        gt = read_frames(cfg.dataroot, str(cfg.version))
        points_known = resolve_points(str(cfg.points), gt)
    except ValueError as e:  # DataError is a ValueError
        return report("motp-data detect", e)
    results = detect_dataroot(gt, Path(str(cfg.profile)).stem, profile, int(cfg.seed), points_known)
    write_detections(out, results)
    n = sum(len(b) for b in results.values())
    mode = "known" if points_known else "unknown (profile's points_unknown values)"
    print(f"wrote {out}: profile {cfg.profile}, seed {cfg.seed}, {len(results)} samples, {n} boxes "
          f"({n / max(len(results), 1):.1f} per sample); lidar point counts {mode} "
          f"[{time.perf_counter() - t0:.1f} s]")
    return 0


def action_help(action: str) -> str:
    """The usage line of ``action`` and its composed defaults (every key it takes, as ``key=value``)."""
    from omegaconf import OmegaConf

    cfg = _compose(ACTION_CONFIGS[action], [])
    return (f"usage: {ACTION_USAGE[action]}\n\ndefaults (conf/{ACTION_CONFIGS[action]}.yaml; override any as key=value):\n"
            + OmegaConf.to_yaml(cfg, resolve=False))


def main(argv: list[str] | None = None) -> int:
    argv = take_debug_flag(sys.argv[1:] if argv is None else list(argv))
    if not argv or argv[0] in (*HELP_FLAGS, "help"):
        print(USAGE)
        return 0 if argv else 2
    action, rest = argv[0], argv[1:]
    if action in ACTION_CONFIGS and any(a in HELP_FLAGS for a in rest):
        print(action_help(action))
        return 0
    actions = {"synth": _synth, "detect": detect, "info": info}
    if action in actions:
        from hydra.errors import HydraException
        from omegaconf.errors import OmegaConfBaseException

        try:
            return actions[action](rest)
        except (InputError, HydraException, OmegaConfBaseException) as e:  # a bad key or value: one line
            return report(f"motp-data {action}", e)
    print(f"motp-data: unknown action {action!r}\n{USAGE}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
