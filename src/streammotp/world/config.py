"""Typed configuration of the synthetic world (filled from ``conf/synth/default.yaml``).

Every field mirrors a key of that file; ``from_mapping`` rejects unknown or missing keys by name so
that a typo in an override fails loudly instead of being ignored.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class KeyframeConfig:
    interval_s: float = 0.5
    offgrid_prob: float = 0.15
    sweep_s: float = 0.05
    jitter_std_s: float = 0.004


@dataclass(frozen=True)
class SimConfig:
    dt: float = 0.2
    warmup_s: float = 8.0


@dataclass(frozen=True)
class TownConfig:
    block_min_m: float = 70.0
    block_max_m: float = 150.0
    lane_width_m: float = 3.5
    two_lane_prob: float = 0.55
    sidewalk_width_m: float = 3.0
    building_setback_m: float = 2.0
    signal_prob: float = 0.6
    signal_green_s: tuple[float, float] = (18.0, 32.0)
    signal_amber_s: float = 3.0
    spawn_margin_m: float = 90.0
    annotation_range_m: float = 80.0
    global_offset_m: tuple[float, float] = (300.0, 2500.0)


@dataclass(frozen=True)
class EgoConfig:
    v0: tuple[float, float] = (6.0, 13.0)
    stationary_prob: float = 0.1
    lidar_height_m: float = 1.84
    lidar_forward_m: float = 0.94


@dataclass(frozen=True)
class IdmConfig:
    time_headway_s: float = 1.3
    min_gap_m: float = 2.0
    accel_exponent: float = 4.0
    comfort_decel: float = 2.2
    max_decel: float = 8.0
    lateral_margin_m: float = 0.4
    lookahead_m: float = 60.0


@dataclass(frozen=True)
class RouteConfig:
    straight_prob: float = 0.7
    left_prob: float = 0.12
    lane_change_prob: float = 0.25
    lane_change_len_m: float = 40.0
    right_turn_radius_m: tuple[float, float] = (6.0, 10.0)
    left_turn_radius_m: tuple[float, float] = (11.0, 17.0)
    bus_stop_prob: float = 0.4
    bus_stop_s: tuple[float, float] = (6.0, 15.0)


@dataclass(frozen=True)
class PedestrianConfig:
    standing_prob: float = 0.25
    speed_mean: float = 1.3
    speed_std: float = 0.25
    pause_rate_per_s: float = 0.02
    pause_s: tuple[float, float] = (2.0, 8.0)
    cross_prob: float = 0.5
    jaywalk_prob: float = 0.1
    speed_noise_std: float = 0.15
    heading_noise_std: float = 0.03


@dataclass(frozen=True)
class AnnotationNoiseConfig:
    pos_std_m: float = 0.02
    yaw_std_rad: float = 0.004
    pedestrian_yaw_std_rad: float = 0.03
    size_std_frac: float = 0.0


@dataclass(frozen=True)
class LidarConfig:
    points_per_m2_at_10m: float = 130.0
    radar_points_vehicle: float = 5.0
    radar_range_m: float = 70.0
    occluder_height_frac: float = 0.7


@dataclass(frozen=True)
class PredictionConfig:
    classes: tuple[str, ...] = ("car", "truck", "bus", "trailer", "motorcycle", "bicycle")
    past_s: float = 2.0
    future_s: float = 6.0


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
    zones_per_scene: float = 1.5
    min_zones_per_scene: int = 1
    cones_per_zone: tuple[int, int] = (4, 10)
    barriers_per_zone: tuple[int, int] = (2, 6)
    construction_vehicle_prob: float = 0.4
    cone_size: tuple[float, float, float] = (0.41, 0.41, 1.07)
    barrier_size: tuple[float, float, float] = (2.4, 0.5, 0.98)
    construction_size: tuple[float, float, float] = (2.8, 6.5, 3.2)


@dataclass(frozen=True)
class WorldConfig:
    """Everything that shapes one simulated scene (not the dataset size or the writer)."""

    frames_per_scene: int = 40
    keyframes: KeyframeConfig = field(default_factory=KeyframeConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    town: TownConfig = field(default_factory=TownConfig)
    ego: EgoConfig = field(default_factory=EgoConfig)
    idm: IdmConfig = field(default_factory=IdmConfig)
    route: RouteConfig = field(default_factory=RouteConfig)
    pedestrian: PedestrianConfig = field(default_factory=PedestrianConfig)
    annotation_noise: AnnotationNoiseConfig = field(default_factory=AnnotationNoiseConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    classes: dict[str, ClassConfig] = field(default_factory=dict)
    statics: StaticsConfig = field(default_factory=StaticsConfig)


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
        unknown = set(top) - required
        if unknown:
            raise ValueError(f"unknown synth config key(s) {sorted(unknown)}")
        missing = required - set(top)
        if missing:
            raise ValueError(f"missing synth config key(s) {sorted(missing)}")
        synth = SynthConfig(
            seed=int(top["seed"]), num_train_scenes=int(top["num_train_scenes"]),
            num_val_scenes=int(top["num_val_scenes"]), frames_per_scene=int(top["frames_per_scene"]),
            detectors=tuple(str(d) for d in top["detectors"]), version=str(top["version"]),
            world=world, prediction=pred,
        )
        synth.validate()
        return synth

    def validate(self) -> None:
        if self.num_train_scenes < 0 or self.num_val_scenes < 0 or self.num_train_scenes + self.num_val_scenes == 0:
            raise ValueError("synth.num_train_scenes + synth.num_val_scenes must be >= 1 (and neither negative)")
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
