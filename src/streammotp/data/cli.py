"""``motp-data ACTION key=value ...``: the first word picks the action.

- ``motp-data info dataroot=D version=V [detections=J] [format=json]`` (config ``conf/data_info.yaml``)
- ``motp-data synth out=DIR ...`` (the synthetic world: ``streammotp.world.cli``)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .errors import DataError

CONF_DIR = Path(__file__).resolve().parents[3] / "conf"
USAGE = ("usage: motp-data info dataroot=D version=V [detections=J] [format=json|text]\n"
         "       motp-data synth out=DIR [key=value ...]")


def _compose(name: str, overrides: list[str]):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name=name, overrides=overrides)


def info(argv: list[str]) -> int:
    from omegaconf import OmegaConf

    from .info import format_text, summarize

    cfg = _compose("data_info", argv)
    missing = [k for k in ("dataroot", "version") if OmegaConf.is_missing(cfg, k)]
    if missing:
        print(f"motp-data info: missing {' and '.join(missing)}=...\n{USAGE}", file=sys.stderr)
        return 2
    if cfg.format not in ("json", "text"):
        print(f"motp-data info: format must be json or text, got {cfg.format!r}", file=sys.stderr)
        return 2
    summary = summarize(cfg.dataroot, cfg.version, cfg.detections)
    if cfg.format == "json":
        keys = ["scenes", "samples", "annotations"] + (["detections"] if cfg.detections else [])
        print(json.dumps({k: summary[k] for k in keys}))
    else:
        print(format_text(summary, cfg.dataroot, cfg.version))
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(USAGE)
        return 0 if argv else 2
    action, rest = argv[0], argv[1:]
    if action == "synth":
        from streammotp.world.cli import main as synth_main

        return synth_main(rest)
    if action == "info":
        try:
            return info(rest)
        except DataError as e:
            print(f"motp-data info: {e}", file=sys.stderr)
            return 2
    print(f"motp-data: unknown action {action!r}\n{USAGE}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
