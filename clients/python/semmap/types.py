"""The values the semmap client takes and returns, as plain dataclasses.

Units: metres, radians, seconds; the map frame has z up and the floor near
z = 0. Results are immutable (frozen dataclasses, tuples); inputs (``Frame``,
``Detection``, ``Filter``) are ordinary dataclasses you build and may change.
None of these types depends on gRPC or on the generated messages.
"""

from __future__ import annotations

import array
import enum
import sys
from dataclasses import dataclass, field
from typing import (
    Any,
    Dict,
    Generic,
    Iterable,
    Iterator,
    List,
    Mapping,
    NamedTuple,
    Optional,
    Sequence,
    Tuple,
    TypeVar,
    Union,
)

import grpc

from .errors import InvalidArgument, SemmapError, error_for

__all__ = [
    "Point2",
    "Point3",
    "Polygon",
    "Box",
    "Circle",
    "Region",
    "Filter",
    "Selector",
    "Representation",
    "OrientedBox",
    "ZRange",
    "Likelihood",
    "PointCloud",
    "RobotSighting",
    "Object",
    "Neighbour",
    "Pair",
    "Results",
    "ObjectChange",
    "ChangeSet",
    "ChangeKind",
    "ChangeEvent",
    "ChangeLog",
    "StageTimings",
    "FrameResult",
    "RobotStats",
    "MapInfo",
    "Intrinsics",
    "Detection",
    "Depth",
    "Frame",
]

T = TypeVar("T")

# --- Geometry -----------------------------------------------------------------


class Point2(NamedTuple):
    """A point on the map's xy plane (metres)."""

    x: float
    y: float


class Point3(NamedTuple):
    """A point in the map frame (metres)."""

    x: float
    y: float
    z: float


def _point2(value: Any, what: str) -> Point2:
    try:
        x, y = value
        return Point2(float(x), float(y))
    except (TypeError, ValueError):
        raise InvalidArgument(f"{what}: expected an (x, y) pair, got {value!r}") from None


@dataclass(frozen=True)
class Polygon:
    """A simple polygon on the xy plane: counter-clockwise, not closed.

    Object footprints are Polygons, and a Polygon is also a query region, so
    ``client.objects(region=table.footprint)`` finds what lies inside a table.
    """

    vertices: Tuple[Point2, ...]

    def __init__(self, vertices: Iterable[Any]) -> None:
        object.__setattr__(
            self, "vertices", tuple(_point2(v, "polygon vertex") for v in vertices)
        )

    def __iter__(self) -> Iterator[Point2]:
        return iter(self.vertices)

    def __len__(self) -> int:
        return len(self.vertices)

    @property
    def area_m2(self) -> float:
        """Enclosed area (shoelace formula); 0 for fewer than 3 vertices."""
        v = self.vertices
        twice = sum(v[i].x * v[(i + 1) % len(v)].y - v[(i + 1) % len(v)].x * v[i].y for i in range(len(v)))
        return abs(twice) / 2.0


@dataclass(frozen=True)
class Box:
    """An axis-aligned query region on the xy plane."""

    min: Point2
    max: Point2

    def __init__(self, min: Any, max: Any) -> None:  # noqa: A002 - the proto's names
        object.__setattr__(self, "min", _point2(min, "Box.min"))
        object.__setattr__(self, "max", _point2(max, "Box.max"))


@dataclass(frozen=True)
class Circle:
    """A circular query region on the xy plane."""

    center: Point2
    radius_m: float

    def __init__(self, center: Any, radius_m: float) -> None:
        object.__setattr__(self, "center", _point2(center, "Circle.center"))
        object.__setattr__(self, "radius_m", float(radius_m))


Region = Union[Box, Polygon, Circle]
"""A query region; :attr:`Filter.region_test` says how a footprint must lie in it."""


@dataclass(frozen=True)
class Filter:
    """Selects objects; every criterion that is set must hold.

    ``labels`` are query terms with the server's synonyms ("cup" finds Mug and
    Coffee cup); any of them may match. ``limit`` 0 means no limit.
    Most methods of :class:`semmap.Client` build a Filter from keyword
    arguments; pass one yourself where a method takes a :data:`Selector`
    and you need more than a label or an id.
    """

    labels: Sequence[str] = ()
    ids: Sequence[int] = ()
    min_likelihood: float = 0.0
    region: Optional[Region] = None
    limit: int = 0
    seen_by: Optional[str] = None
    # Also objects the existence filter has not confirmed yet (mostly ghosts
    # of a wrong box); off: confirmed objects only.
    include_tentative: bool = False
    # How a footprint must lie in ``region``: "centroid" (its area centroid
    # is in it), "intersects" (it touches or overlaps it) or "within" (all of
    # it is in it).
    region_test: str = "centroid"

    def __post_init__(self) -> None:
        # Lists given for labels or ids are kept as tuples: a Filter is a
        # value (hashable, comparable) like the results.
        for name in ("labels", "ids"):
            value = getattr(self, name)
            if isinstance(value, list):
                object.__setattr__(self, name, tuple(value))


Selector = Union[None, str, int, "Object", Sequence[str], Sequence[int], Filter]
"""What a query's subject, reference or support may be given as: ``None``
(any object), a label or query term (``"cup"``), an object id (``3``) or an
:class:`Object`, a sequence of labels or of ids, or a :class:`Filter`."""


class Representation(str, enum.Enum):
    """The parts of an object a reply carries. The default (``None`` in the
    client's methods) is everything except the point cloud."""

    POLYGON = "polygon"
    OBB = "obb"
    CENTROIDS = "centroids"
    Z_RANGE = "z_range"
    LIKELIHOOD = "likelihood"
    POINT_CLOUD = "point_cloud"


# --- Objects --------------------------------------------------------------------


class FrozenMapping(Mapping[str, float]):
    """A read-only dict that can be hashed, so that result values (which are
    frozen) can be set members and dict keys. Compares equal to a dict with
    the same items."""

    __slots__ = ("_items",)

    def __init__(self, items: Any = ()) -> None:
        self._items: Dict[str, float] = dict(items)

    def __getitem__(self, key: str) -> float:
        return self._items[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __hash__(self) -> int:
        return hash(frozenset(self._items.items()))

    def __repr__(self) -> str:
        return repr(self._items)


@dataclass(frozen=True)
class OrientedBox:
    """Oriented rectangle: centre, full side lengths (length >= width) and the
    yaw of the length axis, counter-clockwise from map x."""

    center: Point2
    length_m: float
    width_m: float
    yaw_rad: float


@dataclass(frozen=True)
class ZRange:
    """Height of an object's lowest and highest point."""

    min_m: float
    max_m: float


@dataclass(frozen=True)
class Likelihood:
    """Existence likelihood L = hits / (1 / (hits + misses) + hits + misses)
    over a sliding window of observations (class scale applied)."""

    value: float
    hits: int
    misses: int
    window: Tuple[bool, ...]  # oldest first; True = hit


@dataclass(frozen=True)
class PointCloud:
    """An object's points in the map frame as float32 x, y, z triples."""

    point_count: int
    xyz_f32: bytes  # point_count * 12 bytes, little-endian

    def points(self) -> List[Point3]:
        """The points as a list (no numpy needed)."""
        values = array.array("f")
        values.frombytes(self.xyz_f32)
        if sys.byteorder != "little":
            values.byteswap()
        return [Point3(values[i], values[i + 1], values[i + 2]) for i in range(0, len(values) - 2, 3)]

    def to_numpy(self) -> Any:
        """The points as an (N, 3) float32 numpy array (needs numpy)."""
        import numpy  # optional dependency, only for this method

        return numpy.frombuffer(self.xyz_f32, dtype="<f4").reshape(-1, 3)


@dataclass(frozen=True)
class RobotSighting:
    """One robot's observations of an object (frame timestamps)."""

    robot_id: str
    first_seen_s: float
    last_seen_s: float
    observations: int


@dataclass(frozen=True)
class Object:
    """A mapped object.

    The representation fields (``footprint`` .. ``cloud``) are ``None`` when the
    call did not ask for them; by default every one but ``cloud`` is filled.
    """

    id: int  # unique within its map, never reused
    label: str
    version: int  # the object's own change counter, not a map version
    label_scores: FrozenMapping  # accumulated detection scores per label
    point_count: int
    total_observations: int
    first_seen_s: float  # frame timestamps
    last_seen_s: float
    merges_since_refinement: int
    seen_by: Tuple[RobotSighting, ...]  # ascending robot id
    confirmed: bool = True  # by the existence filter; tentative objects are listed only when asked for
    existence: float = 0.0  # the existence filter's probability (``likelihood`` is the paper's)
    # The map version of the object's last change: ``watch(after_version=...)``
    # or ``changes(after_version=...)`` from it sees what changes it next (0: unknown).
    last_changed_map_version: int = 0
    footprint: Optional[Polygon] = None
    obb: Optional[OrientedBox] = None
    centroid_2d: Optional[Point2] = None
    centroid_3d: Optional[Point3] = None
    z_range: Optional[ZRange] = None
    likelihood: Optional[Likelihood] = None
    cloud: Optional[PointCloud] = None

    @property
    def robots(self) -> Tuple[str, ...]:
        """Ids of the robots that observed the object, ascending."""
        return tuple(s.robot_id for s in self.seen_by)


@dataclass(frozen=True)
class Neighbour:
    """An object and its footprint distance to the query point."""

    object: Object
    distance_m: float


@dataclass(frozen=True)
class Pair:
    """A subject and its reference (near) or support (on). ``distance_m`` is
    the footprint distance for near, the vertical gap for on."""

    subject: Object
    reference: Object
    distance_m: float


class Results(List[T], Generic[T]):
    """A query's answer: a list, plus the map version it was answered from.

    The version is what :meth:`semmap.Client.watch` takes as
    ``after_version`` to follow the map from exactly this state on.
    """

    def __init__(self, items: Iterable[T] = (), map_version: int = 0) -> None:
        super().__init__(items)
        self.map_version = map_version

    def __repr__(self) -> str:
        return f"Results({list.__repr__(self)}, map_version={self.map_version})"


# --- Changes -------------------------------------------------------------------


@dataclass(frozen=True)
class ObjectChange:
    """An object's change within one frame; ``version`` is after the change
    (the last version, for removals)."""

    id: int
    version: int


@dataclass(frozen=True)
class ChangeSet:
    """What one frame changed, each list ascending by id."""

    created: Tuple[ObjectChange, ...] = ()
    updated: Tuple[ObjectChange, ...] = ()
    removed: Tuple[ObjectChange, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.created or self.updated or self.removed)


class ChangeKind(str, enum.Enum):
    CREATED = "created"
    UPDATED = "updated"
    REMOVED = "removed"


@dataclass(frozen=True)
class ChangeEvent:
    """One object's change, as Watch and ListChanges report it."""

    kind: ChangeKind
    map_version: int  # the frame's; several events may share one
    object_id: int
    object_version: int
    object: Optional[Object]  # after the change (removals: its last state), without its cloud
    robot_id: str  # whose frame caused it
    timestamp_s: float  # that frame's timestamp
    recorded_unix_s: float  # server wall clock when it was committed
    # This change confirmed the object (it was new or tentative before); a
    # stream of confirmed objects reports it as CREATED.
    confirms: bool = False


# --- Standing queries ----------------------------------------------------------


class Relation(str, enum.Enum):
    """What a standing query tests: one object, or a pair."""

    MATCHES = "matches"  # an object passing the subject filter (a region query, a label, ...)
    ON = "on"  # a subject on a reference (its support), as Client.on
    NEAR = "near"  # a subject within within_m of a reference, as Client.near


@dataclass(frozen=True)
class StandingQuery:
    """A subscription's predicate (:meth:`semmap.Client.create_subscription`
    builds one from the same arguments as :meth:`~semmap.Client.on` and
    :meth:`~semmap.Client.near`)."""

    relation: Relation
    subject: Filter
    reference: Optional[Filter] = None  # ON: the support; NEAR: what the subject is near
    within_m: float = 0.0  # NEAR


@dataclass(frozen=True)
class Subscription:
    """A named standing query stored with its map: the server evaluates it
    after every frame and keeps its transitions as long as the map's change
    log, so a subscriber that was away resumes without missing any."""

    name: str
    query: StandingQuery
    created_map_version: int  # its events start after it
    created_unix_s: float
    match_count: int  # objects (pairs) satisfying it at map_version
    map_version: int


class TransitionKind(str, enum.Enum):
    INSIDE = "inside"  # satisfies the query as the stream starts (subscribe(inside=True))
    ENTER = "enter"  # started to satisfy it
    EXIT = "exit"  # stopped: moved, shrank, relabelled, its likelihood fell, or removed
    SYNCED = "synced"  # the stream's position (at its start, then every 256 quiet versions): all up to map_version sent


@dataclass(frozen=True)
class SubscriptionEvent:
    """One event of :meth:`semmap.Client.subscribe`. ``subject`` is the object
    (ON / NEAR: the one on or near the reference) as it was at
    ``map_version`` (EXIT by removal: its last state); ``reference`` is set
    for ON and NEAR. SYNCED events carry neither."""

    kind: TransitionKind
    map_version: int
    subscription: str
    subject: Optional[Object]
    reference: Optional[Object]
    robot_id: str  # whose frame caused it (ENTER / EXIT)
    timestamp_s: float
    recorded_unix_s: float


@dataclass(frozen=True)
class ChangeLog:
    """The answer of :meth:`semmap.Client.changes`: events in map-version
    order and the map's version when answered (iterable like a list).

    ``truncated``: the page ended at the limit and more events follow; the
    next page is ``changes(after_version=resume_after_version, ...)``. A map
    version's events are never split between pages."""

    events: Tuple[ChangeEvent, ...]
    map_version: int
    truncated: bool = False
    resume_after_version: int = 0

    def __iter__(self) -> Iterator[ChangeEvent]:
        return iter(self.events)

    def __len__(self) -> int:
        return len(self.events)


# --- Ingest results ------------------------------------------------------------


@dataclass(frozen=True)
class StageTimings:
    """Milliseconds the server spent on one frame, per stage."""

    decode_ms: float = 0.0  # request to engine frame (PNG decoding)
    transform_ms: float = 0.0
    preprocess_ms: float = 0.0
    segmentation_ms: float = 0.0
    assignment_ms: float = 0.0
    association_ms: float = 0.0
    likelihood_ms: float = 0.0
    total_ms: float = 0.0  # engine pipeline, transform to likelihood
    queue_ms: float = 0.0  # waiting behind other frames of the map
    commit_ms: float = 0.0  # the database transaction (shared by frames committed together)


@dataclass(frozen=True)
class FrameResult:
    """The server's answer to one ingested frame.

    ``code`` is ``grpc.StatusCode.OK`` when the frame was applied; otherwise
    ``message`` says why it was refused (naming the field) and the map is
    unchanged. ``changes`` and ``map_version`` are only meaningful when ``ok``.
    """

    sequence: int
    map: str
    robot_id: str
    code: grpc.StatusCode
    message: str
    changes: ChangeSet
    timings: StageTimings
    map_version: int
    observations: int  # detections that produced an object cloud
    durable: bool  # committed to the server's database

    @property
    def ok(self) -> bool:
        return bool(self.code == grpc.StatusCode.OK)

    @property
    def error(self) -> Optional[SemmapError]:
        """The refusal as an exception (not raised), or None when applied."""
        return None if self.ok else error_for(self.code, self.message)

    def raise_for_status(self) -> "FrameResult":
        """Raises :attr:`error` if the frame was refused; returns self otherwise."""
        error = self.error
        if error is not None:
            raise error
        return self


# --- Maps ----------------------------------------------------------------------


@dataclass(frozen=True)
class RobotStats:
    """One robot's frames into one map."""

    robot_id: str
    frames_applied: int
    frames_rejected: int
    last_frame_timestamp_s: float  # the robot's own timestamp of its last applied frame
    last_frame_unix_s: float  # server wall clock when it was applied
    # Server clock minus last_frame_timestamp_s; None unless the robot stamps
    # its frames with Unix time (as far as the server can tell: within a day).
    lag_s: Optional[float]


@dataclass(frozen=True)
class Georeference:
    """Where a map lies on the Earth: its frame is the local east-north-up
    plane at the origin, turned so that +x points to the heading. With one,
    :meth:`Client.export_geojson` gives RFC 7946 WGS84 longitude / latitude."""

    latitude_deg: float  # WGS84, (-90, 90)
    longitude_deg: float  # WGS84, [-180, 180]
    altitude_m: float = 0.0  # of the map's z = 0 above the WGS84 ellipsoid
    x_axis_heading_deg: float = 0.0  # compass heading of +x, clockwise from north; [0, 360)


@dataclass(frozen=True)
class MapInfo:
    """A map's counters."""

    name: str
    object_count: int
    frames_applied: int
    frames_rejected: int
    map_version: int
    last_frame_timestamp_s: float  # of the last applied frame; 0 = none yet
    last_update_unix_s: float  # server wall clock of the last applied frame
    queue_depth: int  # frames waiting
    robots: Tuple[RobotStats, ...]  # ascending robot id
    # Reloaded at start and still reading its point clouds into memory
    # (queries and frames are served meanwhile).
    loading_point_clouds: bool = False
    georeference: Optional[Georeference] = None  # None: a local map


# --- Ingest input --------------------------------------------------------------


@dataclass
class Intrinsics:
    """Pinhole camera intrinsics of the depth image (pixels)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float


@dataclass
class Detection:
    """A 2D detection: label, score in [0, 1], pixel box ``(u_min, v_min,
    u_max, v_max)`` (inclusive, pixel centres at integers, u right, v down)
    and an optional binary mask (width x height bytes, non-zero = object)."""

    label: str
    score: float
    box: Tuple[float, float, float, float]
    mask: Optional[bytes] = None

    def __post_init__(self) -> None:
        try:
            u_min, v_min, u_max, v_max = (float(b) for b in self.box)
        except (TypeError, ValueError):
            raise InvalidArgument(
                f"Detection {self.label!r}: box must be (u_min, v_min, u_max, v_max), got {self.box!r}"
            ) from None
        self.box = (u_min, v_min, u_max, v_max)
        if self.mask is not None:
            self.mask = _as_bytes(self.mask, "B", f"Detection {self.label!r}: mask")


def _as_bytes(data: Any, typecode: str, what: str) -> bytes:
    """Little-endian bytes of raw data: bytes-like objects as they are,
    numpy arrays converted to the type, sequences of numbers packed."""
    if isinstance(data, (bytes, bytearray, memoryview)):
        return bytes(data)
    if hasattr(data, "astype") and hasattr(data, "tobytes"):  # numpy, without importing it
        dtype = {"H": "<u2", "f": "<f4", "B": "u1"}[typecode]
        return bytes(data.astype(dtype, copy=False).tobytes())
    try:
        packed = array.array(typecode, (_flatten(data)))
    except (TypeError, OverflowError) as e:
        raise InvalidArgument(f"{what}: expected bytes, a numpy array or numbers ({e})") from None
    if sys.byteorder != "little" and packed.itemsize > 1:
        packed.byteswap()
    return packed.tobytes()


def _flatten(values: Any) -> Iterator[Any]:
    for v in values:
        if isinstance(v, (list, tuple)):
            yield from _flatten(v)
        else:
            yield v


@dataclass(frozen=True)
class Depth:
    """A depth image of width x height pixels (the frame's intrinsics),
    row-major. 0 (and 65535 for uint16) or non-finite values mean "no
    measurement". Build one with :meth:`uint16_mm`, :meth:`float32_m`,
    :meth:`png` or :meth:`from_array`; the encoding is the proto's field name.
    """

    encoding: str  # "uint16_mm", "float32_m" or "png_uint16_mm"
    data: bytes

    _ENCODINGS = ("uint16_mm", "float32_m", "png_uint16_mm")

    def __post_init__(self) -> None:
        if self.encoding not in self._ENCODINGS:
            raise InvalidArgument(f"Depth.encoding must be one of {', '.join(self._ENCODINGS)}, got {self.encoding!r}")

    @classmethod
    def uint16_mm(cls, data: Any) -> "Depth":
        """Millimetres as uint16: bytes (little-endian), a numpy array or a (nested) list of ints."""
        return cls("uint16_mm", _as_bytes(data, "H", "Depth.uint16_mm"))

    @classmethod
    def float32_m(cls, data: Any) -> "Depth":
        """Metres as float32: bytes (little-endian), a numpy array or a (nested) list of numbers."""
        return cls("float32_m", _as_bytes(data, "f", "Depth.float32_m"))

    @classmethod
    def png(cls, data: bytes) -> "Depth":
        """A 16-bit greyscale PNG of millimetres, sent as it is (the server decodes it)."""
        return cls("png_uint16_mm", bytes(data))

    @classmethod
    def from_array(cls, image: Any) -> "Depth":
        """A numpy depth image: unsigned integers are millimetres, floats metres."""
        kind = getattr(getattr(image, "dtype", None), "kind", None)
        if kind in ("u", "i"):
            return cls.uint16_mm(image)
        if kind == "f":
            return cls.float32_m(image)
        raise InvalidArgument(
            "Depth.from_array needs a numpy array of integers (mm) or floats (m); "
            "for bytes use Depth.uint16_mm, Depth.float32_m or Depth.png"
        )


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@dataclass
class Frame:
    """One RGB-D frame with its detections, as a producer streams it.

    ``t_map_camera`` is the camera-to-map pose, 4x4 (nested rows, 16 values
    row-major, or a numpy array); the camera frame is optical (x right, y down,
    z forward). Give the geometry as ``depth`` (a :class:`Depth`, a numpy
    array, or PNG bytes) or as ``cloud_xyz`` (an organized cloud in the camera
    frame: width x height float32 x, y, z, NaN = no measurement), not both.
    ``sequence`` ``None`` numbers the frame by its position in the stream;
    ``timestamp_s`` ``None`` stamps it with the current Unix time when sent;
    ``robot_id``/``map`` ``None`` take the ingest call's.

    Problems only the server can judge (sizes, a non-rigid pose, a box outside
    the image) come back as an error :class:`FrameResult`, not an exception.
    """

    intrinsics: Intrinsics
    t_map_camera: Any
    depth: Union[Depth, bytes, Any, None] = None
    detections: List[Detection] = field(default_factory=list)
    cloud_xyz: Optional[Any] = None
    sequence: Optional[int] = None
    timestamp_s: Optional[float] = None
    robot_id: Optional[str] = None
    map: Optional[str] = None

    def __post_init__(self) -> None:
        if self.depth is not None and self.cloud_xyz is not None:
            raise InvalidArgument("Frame: give depth or cloud_xyz, not both")
        if isinstance(self.depth, (bytes, bytearray, memoryview)):
            if bytes(self.depth[:8]) != _PNG_SIGNATURE:
                raise InvalidArgument(
                    "Frame.depth: raw bytes are ambiguous; wrap them in Depth.uint16_mm(...) or "
                    "Depth.float32_m(...) (PNG files are recognised by their signature)"
                )
            self.depth = Depth.png(self.depth)
        elif self.depth is not None and not isinstance(self.depth, Depth):
            self.depth = Depth.from_array(self.depth)
        if self.cloud_xyz is not None:
            self.cloud_xyz = _as_bytes(self.cloud_xyz, "f", "Frame.cloud_xyz")
        try:
            pose = [float(v) for v in _flatten(_rows(self.t_map_camera))]
        except (TypeError, ValueError):
            raise InvalidArgument(f"Frame.t_map_camera: expected 4x4 numbers, got {self.t_map_camera!r}") from None
        self.t_map_camera = tuple(pose)


def _rows(matrix: Any) -> Any:
    return matrix.tolist() if hasattr(matrix, "tolist") else matrix
