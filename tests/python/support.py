"""Helpers of the Python client tests: a semmapd child process, polling,
2D geometry to check answers with, and a synthetic scene rendered by ray
casting (a floor and boxes seen by a pinhole camera) for frames whose
objects are known.

Frames: the map has z up and the floor at z = 0; the camera frame is optical
(x right, y down, z forward). Units: metres, pixels. Pure Python.
"""

from __future__ import annotations

import math
import re
import signal
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, List, Optional, Sequence, Tuple

import pytest

import semmap

Vec3 = Tuple[float, float, float]
Matrix4 = Tuple[float, ...]  # 16 values, row-major

REPO = Path(__file__).resolve().parents[2]
SAMPLE_DIR = REPO / "tests" / "data" / "redkitchen-sample"

# --- semmapd ------------------------------------------------------------------

START_TIMEOUT_S = 60.0  # a loaded machine may be slow to start semmapd
STOP_TIMEOUT_S = 30.0
_LISTENING = re.compile(r"listening grpc=(127\.0\.0\.1:[0-9]+) http=(\S+)")


@dataclass
class ServerProcess:
    """A semmapd child process and where it listens."""

    process: subprocess.Popen
    address: str
    log_path: Path
    http_address: str = "off"  # "127.0.0.1:PORT" unless started with --http off

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def stop(self) -> int:
        """SIGTERM, then SIGKILL if it has not exited within STOP_TIMEOUT_S; the exit code."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        return self.process.returncode


def start_semmapd(binary: str, workdir: Path, extra_args: Sequence[str] = (),
                  grpc_address: str = "127.0.0.1:0") -> ServerProcess:
    """Starts semmapd on a free port (or `grpc_address`, e.g. the one a
    stopped server had) with its database and log in `workdir`."""
    workdir.mkdir(parents=True, exist_ok=True)
    log_path = workdir / "semmapd.log"
    args = [binary, "--grpc", grpc_address, "--http", "127.0.0.1:0", *extra_args]
    if "--db" not in extra_args:
        args += ["--db", str(workdir / "semmap.db")]
    with open(log_path, "wb") as log:
        process = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, cwd=workdir)
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        match = _LISTENING.search(log_path.read_text(errors="replace"))
        if match:
            return ServerProcess(process, match.group(1), log_path, match.group(2))
        if process.poll() is not None:
            raise RuntimeError(f"semmapd exited with code {process.returncode} before listening; its log:\n"
                               f"{log_path.read_text(errors='replace')}")
        time.sleep(0.02)
    process.kill()
    process.wait()
    raise RuntimeError(f"semmapd did not report a listening address within {START_TIMEOUT_S:.0f} s")


class Collector:
    """Iterates a stream (a Watch, a subscription) on its own thread,
    keeping every event (or the error)."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream
        self.events: List[Any] = []
        self.error: BaseException | None = None
        self._lock = threading.Lock()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            for event in self.stream:
                with self._lock:
                    self.events.append(event)
        except BaseException as e:  # noqa: BLE001 - checked by the test
            self.error = e

    def count(self) -> int:
        with self._lock:
            return len(self.events)

    def snapshot(self) -> List[Any]:
        with self._lock:
            return list(self.events)

    def stop(self) -> List[Any]:
        self.stream.close()
        self.thread.join(timeout=30)
        assert not self.thread.is_alive(), "closing the stream did not end its iteration"
        assert self.error is None, f"the stream raised {self.error!r}"
        return self.events


def wait_until(
    condition: Callable[[], bool], timeout_s: float = 60.0, interval_s: float = 0.02, what: str = "condition"
) -> None:
    """Polls `condition` until it is true; fails the test after `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout_s:.0f} s waiting for {what}")
        time.sleep(interval_s)


# --- 2D geometry -----------------------------------------------------------------


def point_in_polygon(p: Tuple[float, float], polygon: semmap.Polygon) -> bool:
    """Even-odd rule."""
    inside = False
    v = polygon.vertices
    for i, a in enumerate(v):
        b = v[i - 1]
        if (a.y > p[1]) != (b.y > p[1]):
            x = a.x + (p[1] - a.y) * (b.x - a.x) / (b.y - a.y)
            if x > p[0]:
                inside = not inside
    return inside


def distance_to_boundary(p: Tuple[float, float], polygon: semmap.Polygon) -> float:
    best = math.inf
    v = polygon.vertices
    for i, a in enumerate(v):
        b = v[i - 1]
        dx, dy = b.x - a.x, b.y - a.y
        length2 = dx * dx + dy * dy
        t = 0.0 if length2 == 0 else max(0.0, min(1.0, ((p[0] - a.x) * dx + (p[1] - a.y) * dy) / length2))
        best = min(best, math.dist(p, (a.x + t * dx, a.y + t * dy)))
    return best


def distance_to_footprint(p: Tuple[float, float], polygon: semmap.Polygon) -> float:
    """0 inside, else the distance to the boundary."""
    return 0.0 if point_in_polygon(p, polygon) else distance_to_boundary(p, polygon)


# --- Synthetic scene ---------------------------------------------------------------

SCENE_INTRINSICS = semmap.Intrinsics(width=160, height=120, fx=150.0, fy=150.0, cx=79.5, cy=59.5)


@dataclass(frozen=True)
class SceneBox:
    """An axis-aligned box: centre and full side lengths."""

    center: Vec3
    size: Vec3

    @property
    def corners(self) -> List[Vec3]:
        (x, y, z), (sx, sy, sz) = self.center, self.size
        return [(x + a * sx / 2, y + b * sy / 2, z + c * sz / 2) for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]


def box_on_floor(x: float, y: float, size: Vec3) -> SceneBox:
    return SceneBox((x, y, size[2] / 2), size)


def look_at(eye: Vec3, target: Vec3) -> Matrix4:
    """T_map_camera of a camera at `eye` looking at `target`, image rows level."""
    z = _normalize(_sub(target, eye))
    x = _normalize(_cross(z, (0.0, 0.0, 1.0)))
    y = _cross(z, x)
    return (x[0], y[0], z[0], eye[0],
            x[1], y[1], z[1], eye[1],
            x[2], y[2], z[2], eye[2],
            0.0, 0.0, 0.0, 1.0)


class Scene:
    """The floor z = 0 within a rectangle, and boxes."""

    def __init__(self, floor_min: Tuple[float, float], floor_max: Tuple[float, float], boxes: Sequence[SceneBox]):
        self.floor_min, self.floor_max, self.boxes = floor_min, floor_max, list(boxes)

    def _hit(self, o: Vec3, d: Vec3) -> Optional[float]:
        best: Optional[float] = None
        if d[2] < 0:
            t = -o[2] / d[2]
            x, y = o[0] + t * d[0], o[1] + t * d[1]
            if self.floor_min[0] <= x <= self.floor_max[0] and self.floor_min[1] <= y <= self.floor_max[1]:
                best = t
        for box in self.boxes:
            t_near, t_far = -math.inf, math.inf
            for axis in range(3):
                lo = box.center[axis] - box.size[axis] / 2
                hi = box.center[axis] + box.size[axis] / 2
                if d[axis] == 0.0:
                    if not lo <= o[axis] <= hi:
                        t_near = math.inf
                        break
                    continue
                t1, t2 = (lo - o[axis]) / d[axis], (hi - o[axis]) / d[axis]
                t_near, t_far = max(t_near, min(t1, t2)), min(t_far, max(t1, t2))
            if t_near <= t_far and t_near > 0 and (best is None or t_near < best):
                best = t_near
        return best

    def render_depth_m(self, k: semmap.Intrinsics, t_map_camera: Matrix4) -> List[float]:
        """Depth along the optical axis per pixel, row-major; 0 where nothing is hit."""
        return [z if z is not None else 0.0 for z in self._render(k, t_map_camera)]

    def render_depth_mm(self, k: semmap.Intrinsics, t_map_camera: Matrix4) -> List[int]:
        return [round(z * 1000) if z is not None else 0 for z in self._render(k, t_map_camera)]

    def render_cloud(self, k: semmap.Intrinsics, t_map_camera: Matrix4) -> List[float]:
        """Organized cloud in the camera frame, x y z per pixel; NaN where nothing is hit."""
        out: List[float] = []
        for i, z in enumerate(self._render(k, t_map_camera)):
            if z is None:
                out += [math.nan] * 3
            else:
                u, v = i % k.width, i // k.width
                out += [(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z]
        return out

    def _render(self, k: semmap.Intrinsics, T: Matrix4) -> List[Optional[float]]:
        eye = (T[3], T[7], T[11])
        out: List[Optional[float]] = []
        for v in range(k.height):
            for u in range(k.width):
                c = ((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0)  # camera z = 1: t is the depth
                d = (T[0] * c[0] + T[1] * c[1] + T[2],
                     T[4] * c[0] + T[5] * c[1] + T[6],
                     T[8] * c[0] + T[9] * c[1] + T[10])
                out.append(self._hit(eye, d))
        return out


def project(k: semmap.Intrinsics, T: Matrix4, p: Vec3) -> Tuple[float, float]:
    """Pixel of map point p (in front of the camera)."""
    q = _sub(p, (T[3], T[7], T[11]))
    # camera = R^T (p - eye); R's columns are the camera axes.
    x = T[0] * q[0] + T[4] * q[1] + T[8] * q[2]
    y = T[1] * q[0] + T[5] * q[1] + T[9] * q[2]
    z = T[2] * q[0] + T[6] * q[1] + T[10] * q[2]
    assert z > 0, "the point is behind the camera"
    return k.fx * x / z + k.cx, k.fy * y / z + k.cy


def detection_of(label: str, k: semmap.Intrinsics, T: Matrix4, box: SceneBox, score: float = 0.9) -> semmap.Detection:
    """What a perfect detector reports for `box`: its corners' pixel extent, clipped."""
    pixels = [project(k, T, c) for c in box.corners]
    us, vs = [p[0] for p in pixels], [p[1] for p in pixels]
    return semmap.Detection(
        label=label,
        score=score,
        box=(max(0.0, min(us)), max(0.0, min(vs)), min(k.width - 1.0, max(us)), min(k.height - 1.0, max(vs))),
    )


def _sub(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _normalize(a: Vec3) -> Vec3:
    n = math.sqrt(a[0] ** 2 + a[1] ** 2 + a[2] ** 2)
    return (a[0] / n, a[1] / n, a[2] / n)
