"""Typed configuration of the synthetic world, filled from ``conf/synth/default.yaml`` (the only place
the values live: these classes have no defaults, but for ``ClassConfig.tow_prob``).

The file is flat: :class:`SynthConfig` is the :class:`WorldConfig` the simulator takes plus the dataset's
size, seed, detectors and prediction set, so ``synth.<key>`` on a command line names the field it sets.
:meth:`SynthConfig.load` reads it through the typed OmegaConf path (``config_types.build``): an unknown
or missing key, or a value of the wrong type, fails naming ``synth.<key>``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from streammotp.cli_errors import ConfigError
from streammotp.config_types import build


@dataclass(frozen=True)
class KeyframeConfig:
    """When keyframes are taken (``keyframe_times``)."""

    interval_s: float    # nominal spacing (s)
    offgrid_prob: float  # chance that a keyframe lands one lidar sweep early or late
    sweep_s: float       # lidar sweep period (s)
    jitter_std_s: float  # timestamp noise on top (s)


@dataclass(frozen=True)
class SimConfig:
    dt: float        # simulation step (s); keyframes are interpolated between steps
    warmup_s: float  # simulated time before the first keyframe, for traffic to settle (s)


@dataclass(frozen=True)
class TownConfig:
    """The road grid (``make_town``) and where agents live in it."""

    block_min_m: float          # shortest block side (m) ...
    block_max_m: float          # ... longest (uniform between)
    lane_width_m: float         # (m)
    two_lane_prob: float        # chance that a road has two lanes per direction (else one)
    sidewalk_width_m: float     # (m)
    building_setback_m: float   # gap between sidewalk and building footprint (m)
    signal_prob: float          # chance that an intersection has traffic lights
    signal_green_s: tuple[float, float]  # range of a light's green phase (s)
    signal_amber_s: float       # amber phase (s)
    spawn_margin_m: float       # agents spawn within this distance of the ego's route (m)
    annotation_range_m: float   # objects are annotated within this xy distance of the ego (m)
    global_offset_m: tuple[float, float]  # range of the town origin's random global x, y (m)


@dataclass(frozen=True)
class EgoConfig:
    v0: tuple[float, float]  # range of the ego's desired speed (m/s)
    stationary_prob: float   # chance that the ego waits at the curb for the whole scene
    lidar_height_m: float    # LIDAR_TOP above the ego origin (m)
    lidar_forward_m: float   # ... and ahead of it (m)


@dataclass(frozen=True)
class IdmConfig:
    """The intelligent driver model of every vehicle (``simulate_fleet``)."""

    time_headway_s: float    # desired time gap to the leader (s)
    min_gap_m: float         # bumper gap kept at standstill (m)
    accel_exponent: float    # how acceleration falls towards the desired speed
    comfort_decel: float     # comfortable braking (m/s^2)
    max_decel: float         # hardest braking (m/s^2)
    lateral_margin_m: float  # lateral clearance that makes an object ahead a leader (m)
    lookahead_m: float       # leaders are looked for this far ahead (m)


@dataclass(frozen=True)
class RouteConfig:
    """Vehicle routes (``vehicle_route``): turns at intersections, lane changes, bus stops."""

    straight_prob: float      # at an intersection: chance to go straight ...
    left_prob: float          # ... or turn left (the rest turn right)
    lane_change_prob: float   # per straight stretch of a two-lane road
    lane_change_len_m: float  # length of a lane change (m)
    right_turn_radius_m: tuple[float, float]  # range of right-turn radii (m)
    left_turn_radius_m: tuple[float, float]   # range of left-turn radii (m)
    bus_stop_prob: float      # chance that a bus stops on its route ...
    bus_stop_s: tuple[float, float]  # ... for a time in this range (s)


@dataclass(frozen=True)
class PedestrianConfig:
    """Walkers and standing pedestrians (``pedestrian_route`` and the spawning in ``scene``)."""

    standing_prob: float      # chance that a pedestrian waits in place the whole scene
    speed_mean: float         # walking speed: mean (m/s) ...
    speed_std: float          # ... and spread across walkers (m/s)
    pause_rate_per_s: float   # a walker's stops per second ...
    pause_s: tuple[float, float]  # ... each lasting a time in this range (s)
    cross_prob: float         # at an intersection: chance to cross the road (else turn the corner)
    jaywalk_prob: float       # chance that a walker crosses once mid-block
    speed_noise_std: float    # speed wander along the walk (m/s)
    heading_noise_std: float  # standing pedestrians' turning in place (rad per keyframe)
    walk_heading_std: float   # walkers' body heading wander around their path direction (rad)


@dataclass(frozen=True)
class AnnotationNoiseConfig:
    """Noise on the written GT boxes, as human annotators make it."""

    pos_std_m: float               # centre noise of moving objects (m); static ones keep one box
    yaw_std_rad: float             # heading noise (rad) ...
    pedestrian_yaw_std_rad: float  # ... of pedestrians (rad)
    size_std_frac: float           # relative size noise (0: one size per instance)


@dataclass(frozen=True)
class LidarConfig:
    """Point counts and occlusion (``sense``)."""

    points_per_m2_at_10m: float   # expected lidar points per visible m^2 at 10 m (falls as 1/d^2)
    radar_points_vehicle: float   # expected radar points of a fully visible vehicle at 0 m ...
    radar_range_m: float          # ... falling as exp(-range / this) (m)
    occluder_height_frac: float   # an object occludes another only if at least this fraction of its height


@dataclass(frozen=True)
class PredictionConfig:
    """The prediction challenge's selection written with the dataroot (``maps/prediction``)."""

    classes: tuple[str, ...]  # tracking classes whose instances are prediction targets
    past_s: float             # history a target needs (s) ...
    future_s: float           # ... and future (s)


@dataclass
class ClassConfig:
    """One tracking class (a value of ``classes``; not frozen: OmegaConf makes the node of a frozen
    dataclass read-only, and a dict's elements are made during the merge that fills them)."""

    categories: dict[str, float]  # nuScenes categories and their relative weights
    size_mean: tuple[float, float, float]  # box size w, l, h: mean (m) ...
    size_std: tuple[float, float, float]   # ... and std (m)
    moving_per_km: float  # moving agents per km of lane (vehicles) or sidewalk (pedestrians) near the ego route
    parked_per_km: float  # parked or static ones per km of curb
    v0: tuple[float, float]  # range of the desired speed (m/s)
    a_max: float             # maximum acceleration (m/s^2)
    tow_prob: float = 0.0    # trailers only: chance that a moving truck tows one


@dataclass(frozen=True)
class StaticsConfig:
    """Construction zones of cones and barriers beside the ego's route, some with a parked vehicle."""

    zones_per_scene: float           # expected zones per scene ...
    min_zones_per_scene: int         # ... but at least this many
    cones_per_zone: tuple[int, int]  # range of cones per zone (inclusive)
    barriers_per_zone: tuple[int, int]  # range of barriers per zone (inclusive)
    construction_vehicle_prob: float    # chance that a zone has a construction vehicle
    cone_size: tuple[float, float, float]          # w, l, h (m)
    barrier_size: tuple[float, float, float]       # w, l, h (m)
    construction_size: tuple[float, float, float]  # w, l, h (m)


@dataclass(frozen=True)
class WorldConfig:
    """Everything that shapes one simulated scene (not the dataset size or the writer)."""

    frames_per_scene: int  # keyframes per scene
    keyframes: KeyframeConfig
    sim: SimConfig
    town: TownConfig
    ego: EgoConfig
    idm: IdmConfig
    route: RouteConfig
    pedestrian: PedestrianConfig
    annotation_noise: AnnotationNoiseConfig
    lidar: LidarConfig
    classes: dict[str, ClassConfig]  # per tracking class
    statics: StaticsConfig


@dataclass(frozen=True)
class SynthConfig(WorldConfig):
    """The ``synth`` config group: the world, plus the dataset's size, seed, the detector profiles to
    write and the prediction challenge's selection."""

    seed: int
    num_train_scenes: int
    num_tune_scenes: int
    num_val_scenes: int
    detectors: tuple[str, ...]
    version: str
    prediction: PredictionConfig

    @property
    def tune_scenes(self) -> int:
        """How many of the train scenes form ``synth_tune``: ``num_tune_scenes``, at most half of them
        (a small dataset keeps most of its scenes for training)."""
        return min(self.num_tune_scenes, self.num_train_scenes // 2)

    @staticmethod
    def load(values: Any) -> SynthConfig:
        """The ``synth`` group (a mapping or an OmegaConf node) as a checked ``SynthConfig``."""
        synth = build(SynthConfig, values, "synth", ConfigError)
        synth.validate()
        return synth

    def validate(self) -> None:
        if self.num_train_scenes < 0 or self.num_val_scenes < 0 or self.num_train_scenes + self.num_val_scenes == 0:
            raise ConfigError("synth.num_train_scenes + synth.num_val_scenes must be >= 1 (and neither negative)")
        if self.num_tune_scenes < 0:
            raise ConfigError(f"synth.num_tune_scenes must be >= 0, got {self.num_tune_scenes}")
        if self.frames_per_scene < 2:
            raise ConfigError(f"synth.frames_per_scene must be >= 2, got {self.frames_per_scene}")
        if not self.version.endswith("trainval"):
            raise ConfigError(f"synth.version must end in 'trainval' (official train/val scene names), got {self.version!r}")
        from streammotp.nusc.classes import TRACKING_CLASSES
        missing = set(TRACKING_CLASSES) - set(self.classes)
        if missing:
            raise ConfigError(f"synth.classes lacks tracking class(es) {sorted(missing)}")
