"""nuScenes class vocabularies, as fixed by the format and nuscenes-devkit 1.2.0's evaluation.

These are properties of the dataset format, not tunable settings, so they live in code.
"""

TRACKING_CLASSES: tuple[str, ...] = (
    "car", "truck", "bus", "trailer", "motorcycle", "bicycle", "pedestrian",
)
"""The 7 classes of the tracking benchmark; their index is the class id used in tensors."""

DETECTION_CLASSES: tuple[str, ...] = (
    "car", "truck", "bus", "trailer", "construction_vehicle", "pedestrian", "motorcycle",
    "bicycle", "traffic_cone", "barrier",
)
"""The 10 classes of the detection submission format."""

NON_TRACKING_DETECTION_CLASSES: frozenset[str] = frozenset(DETECTION_CLASSES) - frozenset(TRACKING_CLASSES)

TRACKING_CLASS_RANGE_M: dict[str, float] = {
    "car": 50.0, "truck": 50.0, "bus": 50.0, "trailer": 50.0,
    "motorcycle": 40.0, "bicycle": 40.0, "pedestrian": 40.0,
}
"""Evaluation range per class of the devkit's 'tracking_nips_2019' config (xy distance to ego)."""

VEHICLE_CLASSES: tuple[str, ...] = ("car", "truck", "bus", "trailer", "motorcycle", "bicycle")
"""The paper's Setting 2 evaluates prediction on 'all vehicle classes' (tracking classes but pedestrian)."""

CLASS_SETS: dict[str, tuple[str, ...]] = {"all": TRACKING_CLASSES, "vehicle": VEHICLE_CLASSES}
"""Named class sets of the prediction metrics (``motp-score --classes``)."""


def class_set_label(classes) -> str:
    """``all`` / ``vehicle`` for a named set (any order), else the comma-joined names: what a metric set covered."""
    chosen = set(classes)
    for name, members in CLASS_SETS.items():
        if chosen == set(members):
            return name
    return ",".join(c for c in TRACKING_CLASSES if c in chosen)

_CATEGORY_TO_TRACKING: dict[str, str] = {
    "vehicle.car": "car",
    "vehicle.truck": "truck",
    "vehicle.bus.rigid": "bus",
    "vehicle.bus.bendy": "bus",
    "vehicle.trailer": "trailer",
    "vehicle.motorcycle": "motorcycle",
    "vehicle.bicycle": "bicycle",
    "human.pedestrian.adult": "pedestrian",
    "human.pedestrian.child": "pedestrian",
    "human.pedestrian.construction_worker": "pedestrian",
    "human.pedestrian.police_officer": "pedestrian",
}

BICYCLE_RACK_CATEGORY = "static_object.bicycle_rack"


def category_to_tracking_name(category_name: str) -> str | None:
    """The tracking class of a nuScenes category, or None (same mapping as the devkit's)."""
    return _CATEGORY_TO_TRACKING.get(category_name)


def tracking_class_index(name: str) -> int:
    """Index of a tracking class name; raises ValueError naming the bad class."""
    try:
        return TRACKING_CLASSES.index(name)
    except ValueError:
        raise ValueError(f"unknown tracking class {name!r}; expected one of {TRACKING_CLASSES}") from None
