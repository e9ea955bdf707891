"""The config groups with a dataclass schema (config_types.register): one source of truth for each key's
default, and a value of the wrong type refused when the config is composed, naming the key."""

from __future__ import annotations

import subprocess
import sys

import pytest
from omegaconf import OmegaConf
from omegaconf.errors import ValidationError

from streammotp.config_types import SCHEMA, build, config_error_message, schema
from streammotp.data.config import DataConfig
from streammotp.engine.config import LoggerConfig, TrainConfig
from streammotp.hydra_app import compose
from streammotp.model.config import ModelConfig
from streammotp.resources import conf_dir
from streammotp.tracking.config import EvalConfig, KalmanConfig
from streammotp.world.profile import DetectorConfig

GROUPS = {"data": DataConfig, "detector": DetectorConfig, "eval": EvalConfig, "eval/kalman": KalmanConfig,
          "logger": LoggerConfig, "model": ModelConfig, "train": TrainConfig}


def _flat(tree, prefix=""):
    for key, value in tree.items():
        if isinstance(value, dict) and value:
            yield from _flat(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def _base(group: str, option: str) -> dict:
    """What an option of ``group`` starts from: the schema's defaults, then its ``defaults`` options'."""
    raw = OmegaConf.to_container(OmegaConf.load(conf_dir() / group / f"{option}.yaml"), resolve=False)
    values = OmegaConf.to_container(schema(GROUPS[group]), resolve=False)
    for parent in raw.get("defaults", []):
        if isinstance(parent, str) and parent not in (SCHEMA, "_self_"):
            values = OmegaConf.to_container(OmegaConf.merge(_base(group, parent), _own(group, parent)),
                                            resolve=False)
    return values


def _own(group: str, option: str) -> dict:
    raw = OmegaConf.to_container(OmegaConf.load(conf_dir() / group / f"{option}.yaml"), resolve=False)
    raw.pop("defaults", None)
    return raw


@pytest.mark.parametrize("group", sorted(GROUPS))
def test_no_option_restates_a_default(group):
    """Each option's YAML sets only values that differ from what it builds on (the schema's defaults and
    the options it names first), so a default lives in the dataclass alone."""
    options = sorted(p.stem for p in (conf_dir() / group).glob("*.yaml"))
    assert options
    for option in options:
        raw = OmegaConf.to_container(OmegaConf.load(conf_dir() / group / f"{option}.yaml"), resolve=False)
        assert raw.get("defaults", [None])[0] in (SCHEMA, *options), (group, option, raw.get("defaults"))
        base = dict(_flat(_base(group, option)))
        repeated = [(k, v) for k, v in _flat(_own(group, option)) if k in base and base[k] == v
                    and type(base[k]) is type(v)]
        assert not repeated, f"conf/{group}/{option}.yaml repeats the default of {repeated}"


@pytest.mark.parametrize("override, key, expected", [
    ("model.dim=abc", "model.dim", "an integer"),
    ("train.lr=fast", "train.lr", "a number"),
    ("train.memory_sampling.start_epoch=soon", "train.memory_sampling.start_epoch", "a number"),
    ("data.slice_len=3.5", "data.slice_len", "an integer"),
    ("data.tracklets.fp_prob=high", "data.tracklets.fp_prob", "a number"),
    ("eval.max_boxes=many", "eval.max_boxes", "an integer"),
    ("eval.gate_m=3", "eval.gate_m", "a mapping"),
    ("eval.kalman.max_age=many", "eval.kalman.max_age", "an integer"),
    ("eval.kalman.second_stage_score=high", "eval.kalman.second_stage_score", "a number or null"),
    ("logger.heartbeat_s=often", "logger.heartbeat_s", "a number"),
    ("detector.profile.range_m=far", "detector.profile.range_m", "a number"),
    ("detector.profile.siblings.offset_m=0.5", "detector.profile.siblings.offset_m", "a list"),
])
def test_a_wrong_type_fails_at_composition_naming_the_key(override, key, expected):
    with pytest.raises(Exception) as caught:
        compose(overrides=["paths.root=/x", override])
    cause = caught.value.__cause__
    assert isinstance(cause, ValidationError), repr(caught.value)
    assert config_error_message(cause).startswith(f"{key}=") and f"expected {expected}" in config_error_message(cause)


def test_the_default_options_compose_to_the_dataclass_defaults():
    """With the paper's extensions (none), the default options add nothing to the model and train
    schemas, and the composed nodes are typed by them."""
    cfg = compose(overrides=["paths.root=/x", "extensions=paper"])
    assert OmegaConf.get_type(cfg.model) is ModelConfig and OmegaConf.get_type(cfg.train) is TrainConfig
    assert build(ModelConfig, cfg.model, "model") == ModelConfig()
    assert build(TrainConfig, cfg.train, "train") == TrainConfig()


def test_composing_the_root_config_loads_no_torch():
    """Every Hydra app and sweep cell composes before it runs: the schemas live in torch-free modules,
    so a bad command line fails (and ``--cfg job`` prints) in a second, not after importing torch."""
    code = ("import sys; from streammotp.hydra_app import compose; compose(overrides=['paths.root=/x']); "
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'tensordict', 'torchrl', 'mlflow'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
