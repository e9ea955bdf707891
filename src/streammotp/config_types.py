"""The config dataclasses as Hydra structured configs. The ``data``, ``detector``, ``eval``, ``eval/kalman``,
``logger``, ``model`` and ``train`` groups have a dataclass as their schema (stored in Hydra's ConfigStore as
``<group>/schema`` by :func:`register`; each option of the group starts ``defaults: [schema, _self_]``, or
with another option that does): the dataclass holds every key, its type and its default, the group's YAML
files only what an option changes. A value of the wrong type then fails at composition, and :func:`build`
makes the dataclass from a plain mapping (a checkpoint's saved config, library callers, the synth group)
through the same OmegaConf schema.

A field whose YAML value may be written as an integer (epochs, minutes) is ``float | int``: OmegaConf
would turn the ``2`` of a plain ``float`` field into ``2.0``, and the composed config (run params, the
sweep cells' hash) would change with it."""

from __future__ import annotations

import dataclasses
import functools
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

from streammotp.cli_errors import ConfigError

T = TypeVar("T")

SCHEMA = "schema"
"""The name of a group's schema node: a group's YAML option starts ``defaults: [schema, _self_]``."""


@functools.cache
def register() -> None:
    """Store each config group's dataclass in Hydra's ConfigStore (``<group>/schema``); called before
    any composition (:func:`streammotp.hydra_app.compose`, the Hydra apps)."""
    from hydra.core.config_store import ConfigStore

    from streammotp.data.config import DataConfig
    from streammotp.engine.config import LoggerConfig, TrainConfig
    from streammotp.model.config import ModelConfig
    from streammotp.tracking.config import EvalConfig, KalmanConfig
    from streammotp.world.profile import DetectorConfig

    store = ConfigStore.instance()
    for group, cls in (("data", DataConfig), ("detector", DetectorConfig), ("eval", EvalConfig),
                       ("eval/kalman", KalmanConfig), ("logger", LoggerConfig), ("model", ModelConfig),
                       ("train", TrainConfig)):
        store.store(group=group, name=SCHEMA, node=schema(cls))


def schema(cls: type) -> Any:
    """``cls``'s defaults as a writable OmegaConf node typed by its fields (OmegaConf makes the node of a
    frozen dataclass read-only, which would refuse every override)."""
    from omegaconf import OmegaConf

    node = OmegaConf.structured(cls)
    _writable(node)
    return node


def _writable(node: Any) -> None:
    from omegaconf import DictConfig, ListConfig, OmegaConf

    OmegaConf.set_readonly(node, None)
    if node._is_none() or node._is_missing():
        return
    for key in (node.keys() if isinstance(node, DictConfig) else range(len(node))):
        child = node._get_node(key)
        if isinstance(child, (DictConfig, ListConfig)):
            _writable(child)
        elif child._get_node_flag("readonly") is not None:
            OmegaConf.set_readonly(child, None)


def build(cls: type[T], values: Any, prefix: str, error: type[Exception] = ConfigError) -> T:
    """A ``cls`` from ``values`` (a mapping or an OmegaConf node, resolved first) merged over its defaults;
    an unknown or missing key or a value of the wrong type is ``error`` naming ``prefix.key``. Lists given
    for tuple fields become tuples (of the fixed length a ``tuple[float, float]`` field says)."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    if OmegaConf.is_config(values):
        values = OmegaConf.to_container(values, resolve=True)
    try:
        obj = OmegaConf.to_object(OmegaConf.merge(schema(cls), values))
    except OmegaConfBaseException as err:
        raise error(config_error_message(err, prefix)) from None
    return _tuples(obj, cls, prefix, error)


def config_error_message(err: Exception, prefix: str = "") -> str:
    """One line for an OmegaConf error: ``prefix.key=value: expected <type>`` or the unknown key."""
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError, MissingMandatoryValue, ValidationError

    key = ".".join(k for k in (prefix, str(getattr(err, "full_key", "") or "")) if k)
    if isinstance(err, MissingMandatoryValue):
        return f"missing config key {key} (set {key}=<value>)"
    if isinstance(err, (ConfigKeyError, ConfigAttributeError)):
        known = _known_keys(getattr(err, "object_type", None))
        return f"unknown config key {key}" + (f"; known: {known}" if known else "")
    if isinstance(err, ValidationError) and getattr(err, "ref_type", None) is not None:
        expected = _describe(_field_hint(err))
        return f"{key}={err.value!r}: expected {expected} (set {key}=<value>)"
    return f"{key}: {getattr(err, 'msg', str(err))}"


def _field_hint(err: Any) -> Any:
    """The annotation of the field ``err`` is about (OmegaConf keeps only a simplified ``ref_type``)."""
    owner, key = getattr(err, "object_type", None), getattr(err, "key", None)
    if dataclasses.is_dataclass(owner) and key is not None:
        hints = typing.get_type_hints(owner)
        if key in hints:
            return hints[key]
    if isinstance(key, int) and typing.get_origin(err.ref_type) in (tuple, list):  # an item of a list
        return typing.get_args(err.ref_type)[0]
    return err.ref_type


def _known_keys(owner: Any) -> list[str]:
    return sorted(f.name for f in dataclasses.fields(owner)) if dataclasses.is_dataclass(owner) else []


def _tuples(obj: Any, hint: Any, where: str, error: type[Exception]) -> Any:
    """``obj`` (typed ``hint``, at key ``where``) with the lists OmegaConf returns for tuple-typed fields
    turned back into tuples, in dataclasses and the values of dict fields; a fixed-length tuple of the
    wrong length is ``error`` (OmegaConf types a tuple's items, not their count)."""
    if dataclasses.is_dataclass(obj):
        hints = typing.get_type_hints(type(obj))
        changes = {}
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            new = _tuples(value, hints[f.name], f"{where}.{f.name}", error)
            if new is not value:
                changes[f.name] = new
        return dataclasses.replace(obj, **changes) if changes else obj
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        kinds = [a for a in args if a is not type(None)]
        return _tuples(obj, kinds[0], where, error) if len(kinds) == 1 else obj
    if origin is dict and isinstance(obj, dict) and len(args) == 2:
        new = {k: _tuples(v, args[1], f"{where}.{k}", error) for k, v in obj.items()}
        return new if any(new[k] is not v for k, v in obj.items()) else obj
    if origin is tuple and isinstance(obj, (list, tuple)):
        if args and args[-1] is not Ellipsis and len(obj) != len(args):
            raise error(f"{where}={list(obj)!r}: expected a list of {len(args)} values (set {where}=<value>)")
        return tuple(obj)
    return obj


def _describe(hint: Any) -> str:
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        said = list(dict.fromkeys(_describe(a) for a in typing.get_args(hint)))
        return " or ".join(d for d in said if not (d == "an integer" and "a number" in said))
    if hint is type(None):
        return "null"
    names = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}
    if hint in names:
        return names[hint]
    origin = typing.get_origin(hint) or hint
    if origin in (tuple, list):
        return "a list"
    if origin in (dict, Mapping) or dataclasses.is_dataclass(hint):
        return "a mapping"
    return getattr(hint, "__name__", str(hint))
