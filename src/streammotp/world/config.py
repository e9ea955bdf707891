"""Typed configuration of the synthetic world, filled from ``conf/synth/default.yaml`` (the only place
the values live: these classes have no defaults).

Every field mirrors a key of that file; ``from_mapping`` rejects unknown or missing keys by name so
that a typo in an override fails loudly instead of being ignored.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class KeyframeConfig:
    interval_s: float
    offgrid_prob: float
    sweep_s: float
    jitter_std_s: float


@dataclass(frozen=True)
class SimConfig:
    dt: float
    warmup_s: float


@dataclass(frozen=True)
class TownConfig:
    block_min_m: float
    block_max_m: float
    lane_width_m: float
    two_lane_prob: float
    sidewalk_width_m: float
    building_setback_m: float
    signal_prob: float
    signal_green_s: tuple[float, float]
    signal_amber_s: float
    spawn_margin_m: float
    annotation_range_m: float
    global_offset_m: tuple[float, float]


@dataclass(frozen=True)
class EgoConfig:
    v0: tuple[float, float]
    stationary_prob: float
    lidar_height_m: float
    lidar_forward_m: float


@dataclass(frozen=True)
class IdmConfig:
    time_headway_s: float
    min_gap_m: float
    accel_exponent: float
    comfort_decel: float
    max_decel: float
    lateral_margin_m: float
    lookahead_m: float


@dataclass(frozen=True)
class RouteConfig:
    straight_prob: float
    left_prob: float
    lane_change_prob: float
    lane_change_len_m: float
    right_turn_radius_m: tuple[float, float]
    left_turn_radius_m: tuple[float, float]
    bus_stop_prob: float
    bus_stop_s: tuple[float, float]


@dataclass(frozen=True)
class PedestrianConfig:
    standing_prob: float
    speed_mean: float
    speed_std: float
    pause_rate_per_s: float
    pause_s: tuple[float, float]
    cross_prob: float
    jaywalk_prob: float
    speed_noise_std: float
    heading_noise_std: float
    walk_heading_std: float


@dataclass(frozen=True)
class AnnotationNoiseConfig:
    pos_std_m: float
    yaw_std_rad: float
    pedestrian_yaw_std_rad: float
    size_std_frac: float


@dataclass(frozen=True)
class LidarConfig:
    points_per_m2_at_10m: float
    radar_points_vehicle: float
    radar_range_m: float
    occluder_height_frac: float


@dataclass(frozen=True)
class PredictionConfig:
    classes: tuple[str, ...]
    past_s: float
    future_s: float


@dataclass(frozen=True)
class ClassConfig:
    categories: dict[str, float]
    size_mean: tuple[float, float, float]
    size_std: tuple[float, float, float]
    moving_per_km: float
    parked_per_km: float
    v0: tuple[float, float]
    a_max: float
    tow_prob: float = 0.0


@dataclass(frozen=True)
class StaticsConfig:
    zones_per_scene: float
    min_zones_per_scene: int
    cones_per_zone: tuple[int, int]
    barriers_per_zone: tuple[int, int]
    construction_vehicle_prob: float
    cone_size: tuple[float, float, float]
    barrier_size: tuple[float, float, float]
    construction_size: tuple[float, float, float]


@dataclass(frozen=True)
class WorldConfig:
    """Everything that shapes one simulated scene (not the dataset size or the writer)."""

    frames_per_scene: int
    keyframes: KeyframeConfig
    sim: SimConfig
    town: TownConfig
    ego: EgoConfig
    idm: IdmConfig
    route: RouteConfig
    pedestrian: PedestrianConfig
    annotation_noise: AnnotationNoiseConfig
    lidar: LidarConfig
    classes: dict[str, ClassConfig]
    statics: StaticsConfig


@dataclass(frozen=True)
class SynthConfig:
    """The ``synth`` config group: dataset size, seed, detector profiles to write, and the world."""

    seed: int
    num_train_scenes: int
    num_val_scenes: int
    frames_per_scene: int
    detectors: tuple[str, ...]
    version: str
    world: WorldConfig
    prediction: PredictionConfig
    num_tune_scenes: int = 0

    @property
    def tune_scenes(self) -> int:
        """How many of the train scenes form ``synth_tune``: ``num_tune_scenes``, at most half of them
        (a small dataset keeps most of its scenes for training)."""
        return min(self.num_tune_scenes, self.num_train_scenes // 2)

    @staticmethod
    def from_mapping(cfg: Mapping[str, Any]) -> SynthConfig:
        cfg = dict(cfg)
        world_keys = {f.name for f in dataclasses.fields(WorldConfig)} - {"frames_per_scene"}
        top = {k: cfg.pop(k) for k in list(cfg) if k not in world_keys and k != "prediction"}
        pred = _build(PredictionConfig, cfg.pop("prediction", {}), "synth.prediction")
        world_map = dict(cfg)
        world_map["frames_per_scene"] = top.get("frames_per_scene", 40)
        world = _build(WorldConfig, world_map, "synth")
        required = {"seed", "num_train_scenes", "num_val_scenes", "frames_per_scene", "detectors", "version"}
        unknown = set(top) - required - {"num_tune_scenes"}
        if unknown:
            raise ValueError(f"unknown synth config key(s) {sorted(unknown)}")
        missing = required - set(top)
        if missing:
            raise ValueError(f"missing synth config key(s) {sorted(missing)}")
        synth = SynthConfig(
            seed=int(top["seed"]), num_train_scenes=int(top["num_train_scenes"]),
            num_val_scenes=int(top["num_val_scenes"]), frames_per_scene=int(top["frames_per_scene"]),
            detectors=tuple(str(d) for d in top["detectors"]), version=str(top["version"]),
            world=world, prediction=pred, num_tune_scenes=int(top.get("num_tune_scenes", 0)),
        )
        synth.validate()
        return synth

    def validate(self) -> None:
        if self.num_train_scenes < 0 or self.num_val_scenes < 0 or self.num_train_scenes + self.num_val_scenes == 0:
            raise ValueError("synth.num_train_scenes + synth.num_val_scenes must be >= 1 (and neither negative)")
        if self.num_tune_scenes < 0:
            raise ValueError(f"synth.num_tune_scenes must be >= 0, got {self.num_tune_scenes}")
        if self.frames_per_scene < 2:
            raise ValueError(f"synth.frames_per_scene must be >= 2, got {self.frames_per_scene}")
        if not self.version.endswith("trainval"):
            raise ValueError(f"synth.version must end in 'trainval' (official train/val scene names), got {self.version!r}")
        from streammotp.nusc.classes import TRACKING_CLASSES
        missing = set(TRACKING_CLASSES) - set(self.world.classes)
        if missing:
            raise ValueError(f"synth.classes lacks tracking class(es) {sorted(missing)}")


def _build(cls: type, data: Any, where: str) -> Any:
    """Instantiate dataclass ``cls`` from a mapping, recursively, naming the bad key on error."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{where} must be a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ValueError(f"unknown config key(s) {sorted(f'{where}.{k}' for k in unknown)}")
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ValueError(f"missing config key {where}.{f.name}")
            continue
        kwargs[f.name] = _convert(hints[f.name], data[f.name], f"{where}.{f.name}")
    return cls(**kwargs)


def _convert(tp: Any, value: Any, where: str) -> Any:
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, where)
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ValueError(f"{where} must be a mapping")
        return {str(k): _convert(args[1], v, f"{where}.{k}") for k, v in value.items()}
    if origin is tuple:
        items = list(value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, where) for v in items)
        if len(items) != len(args):
            raise ValueError(f"{where} must have {len(args)} entries, got {len(items)}")
        return tuple(_convert(a, v, where) for a, v in zip(args, items))
    if origin in (typing.Union, types.UnionType):
        return value
    try:
        return tp(value)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: cannot read {value!r} as {tp.__name__}") from None
