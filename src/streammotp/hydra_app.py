"""The start shared by the Hydra commands (``motp-train``, ``motp-eval``).

Hydra makes the run folder (``hydra.run.dir``: ``runs/<date>/<time>``) before the task runs, so a bad
value or an absent dataset found by the task would leave a folder (and ``mlflow.db``) behind, after the
imports and the data loading. Here the config a plain run composes is checked first, with no run folder;
errors the user can fix are one line (:mod:`streammotp.cli_errors`); and a run that still fails before
it starts, or a resume that continues in its own folder, removes the folder Hydra made for it.
"""

from __future__ import annotations

import functools
import logging
import shutil
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from streammotp.cli_errors import ConfigError, reported, take_debug_flag
from streammotp.config_types import config_error_message, register
from streammotp.resources import conf_dir


def run_app(prog: str, usage: str, task: Callable[[Any], Any], check: Callable[[Any], None]) -> None:
    """``hydra.main`` on ``conf/config.yaml`` around ``task``; ``check(cfg)`` gets the composed config (with
    its ``hydra`` node) of a plain run before Hydra starts. ``--help``: :func:`help_text`."""
    import hydra
    from hydra._internal.utils import get_args_parser

    argv = take_debug_flag(sys.argv[1:])
    sys.argv = [sys.argv[0], *argv]
    args = get_args_parser().parse_args(argv)
    if args.help:
        print(help_text(prog, usage))
        raise SystemExit(0)
    if not (args.multirun or args.cfg or args.info or args.shell_completion or args.hydra_help
            or args.experimental_rerun or args.config_path or args.config_name or args.config_dir):
        with reported(prog, ValueError):  # a check raises ValueError only for a config value it refuses
            _check_composed(args.overrides, check)

    @functools.wraps(task)  # Hydra names the job (and its log file) after the wrapped task's module
    def job(cfg):
        with reported(prog, on_error=lambda: leave_output_dir(_root(cfg))):
            return task(cfg)

    register()
    hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")(job)()


def compose(config_name: str = "config", overrides: Sequence[str] = (), *, job_name: str = "app",
            return_hydra_config: bool = False):
    """``conf/<config_name>.yaml`` composed with ``overrides`` outside a Hydra app (the data commands, the
    demo, the sweep driver, tests). ``${hydra:...}`` resolves only with ``return_hydra_config``."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    if config_name == "config":  # only the root config uses the groups' schemas
        register()
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3", job_name=job_name):
        return hydra_compose(config_name=config_name, overrides=list(overrides), return_hydra_config=return_hydra_config)


def help_text(prog: str, usage: str) -> str:
    """``usage``, the config groups of ``conf/`` and their options, and where the rest is: Hydra's own
    ``--help`` prints the whole composed config after listing the groups in many seconds."""
    folder_root = conf_dir()
    groups = []
    for folder in sorted(p for p in folder_root.rglob("*") if p.is_dir()):
        name = folder.relative_to(folder_root).as_posix()
        options = sorted(f.stem for f in folder.glob("*.yaml"))
        if options and not name.startswith("hydra"):
            groups.append(f"  {name}: {', '.join(options)}")
    return "\n".join([
        usage.rstrip(), "", "Config groups (group=option; conf/, root config conf/config.yaml):", *groups, "",
        f"Any key: key=value. The composed config: {prog} --cfg job [key=value ...]; Hydra's own flags: --hydra-help.",
        "An error in the input is one line (exit 2); --debug or HYDRA_FULL_ERROR=1 shows its traceback."])


def _check_composed(overrides: list[str], check: Callable[[Any], None]) -> None:
    from hydra.core.hydra_config import HydraConfig
    from omegaconf.errors import OmegaConfBaseException, ValidationError

    try:
        cfg = compose(overrides=overrides, return_hydra_config=True)
    except Exception as err:  # noqa: BLE001 - a typo or a sweep value: hydra.main says it in its own words
        if isinstance(err.__cause__, ValidationError):  # a value the schema's field type refuses
            raise ConfigError(config_error_message(err.__cause__)) from None
        return

    HydraConfig.instance().set_config(cfg)  # ${hydra:runtime.cwd} in paths.root
    try:
        check(cfg)
    except OmegaConfBaseException:  # a value that does not resolve: hydra.main says it in its own words
        return
    finally:
        HydraConfig.instance().cfg = None


def _root(cfg) -> Path | None:
    from omegaconf import OmegaConf

    root = OmegaConf.select(cfg, "paths.root", default=None)
    return Path(str(root)).resolve() if root else None


def leave_output_dir(root: Path | None, move_log_to: Path | None = None) -> None:
    """Remove this Hydra job's run folder, and the parents below ``root`` it leaves empty, when it holds
    nothing but Hydra's own files (``.hydra/``, the job log); ``move_log_to``: the folder the job log
    continues in (with what it held). No Hydra job, or a folder the run wrote to: nothing happens."""
    try:
        from hydra.core.hydra_config import HydraConfig

        hc = HydraConfig.get()
    except ValueError:  # not under a Hydra app (library use, the demo)
        return
    folder = Path(hc.runtime.output_dir).resolve()
    own = {f"{hc.job.name}.log", *([str(hc.output_subdir)] if hc.output_subdir else [])}
    if not folder.is_dir() or any(p.name not in own for p in folder.iterdir()):
        return
    for handler in list(logging.getLogger().handlers):
        if not isinstance(handler, logging.FileHandler) or Path(handler.baseFilename).parent != folder:
            continue
        handler.close()  # a FileHandler reopens its (new) file on the next record
        if move_log_to is None:
            logging.getLogger().removeHandler(handler)
            continue
        target = Path(move_log_to) / Path(handler.baseFilename).name
        with open(handler.baseFilename, "rb") as src, open(target, "ab") as dst:
            shutil.copyfileobj(src, dst)
        handler.baseFilename = str(target)
    shutil.rmtree(folder, ignore_errors=True)
    parent = folder.parent
    while root is not None and parent != root and parent.is_relative_to(root) and not any(parent.iterdir()):
        parent.rmdir()
        parent = parent.parent
