#!/usr/bin/python3
"""Writes the seed corpus of the fuzz targets (tests/fuzz/corpus/<target>/)
from real data: frames of tests/data/redkitchen-sample (depth PNGs, poses,
detections) and the example requests and config of the docs.

    tests/fuzz/make_corpus.py        # rewrites tests/fuzz/corpus/ (runs /usr/bin/python3)

Needs only what deploy/install-deps.sh installs: Debian's python3, protoc (the
IngestRequest messages are encoded with Python classes that protoc generates
from proto/ into a temporary directory) and python3-protobuf. PNGs are read
and written with zlib here (16-bit greyscale only), so that no image library
is needed. The output is deterministic; the corpus stays well under 2 MB.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import zlib

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SAMPLE = os.path.join(ROOT, "tests", "data", "redkitchen-sample")
CORPUS = os.path.join(ROOT, "tests", "fuzz", "corpus")
SCALE = 8  # seed frames keep every 8th pixel of each 8th row: 640x480 -> 80x60
FRAMES = [0, 16, 32, 48, 64]  # the sample's first five frames


# --- PNG (16-bit greyscale) --------------------------------------------------

def png_chunks(data: bytes):
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    at = 8
    while at < len(data):
        (length,) = struct.unpack(">I", data[at:at + 4])
        yield data[at + 4:at + 8], data[at + 8:at + 8 + length]
        at += 12 + length


def paeth(a: int, b: int, c: int) -> int:
    p = a + b - c
    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
    return a if pa <= pb and pa <= pc else (b if pb <= pc else c)


def read_depth_png(path: str):
    """(width, height, rows of uint16) of a non-interlaced 16-bit greyscale PNG."""
    with open(path, "rb") as f:
        data = f.read()
    idat = b""
    for kind, body in png_chunks(data):
        if kind == b"IHDR":
            width, height, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", body)
            assert (depth, colour, interlace) == (16, 0, 0), f"{path}: not 16-bit greyscale, non-interlaced"
        elif kind == b"IDAT":
            idat += body
    raw = zlib.decompress(idat)
    stride, bpp = width * 2, 2
    rows, previous, at = [], bytearray(stride), 0
    for _ in range(height):
        kind, line = raw[at], bytearray(raw[at + 1:at + 1 + stride])
        at += 1 + stride
        for i in range(stride):
            a = line[i - bpp] if i >= bpp else 0
            b = previous[i]
            c = previous[i - bpp] if i >= bpp else 0
            line[i] = (line[i] + (0, a, b, (a + b) // 2, paeth(a, b, c))[kind]) & 0xFF
        rows.append(list(struct.unpack(f">{width}H", bytes(line))))
        previous = line
    return width, height, rows


def chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)


ADAM7 = [(0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4), (0, 2, 2, 4), (1, 0, 2, 2), (0, 1, 1, 2)]


def write_png(rows, bit_depth: int = 16, interlace: bool = False, extra: bytes = b"") -> bytes:
    """Greyscale PNG of `rows` (filter 0 on every line), optionally Adam7."""
    height, width = len(rows), len(rows[0])
    fmt = ">{}H" if bit_depth == 16 else ">{}B"
    lines = b""
    if interlace:
        for x0, y0, dx, dy in ADAM7:
            for y in range(y0, height, dy):
                pixels = [rows[y][x] for x in range(x0, width, dx)]
                if pixels:
                    lines += b"\x00" + struct.pack(fmt.format(len(pixels)), *pixels)
    else:
        for row in rows:
            lines += b"\x00" + struct.pack(fmt.format(width), *row)
    header = struct.pack(">IIBBBBB", width, height, bit_depth, 0, 0, 0, 1 if interlace else 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + extra + chunk(b"IDAT", zlib.compress(lines, 9)) +
            chunk(b"IEND", b""))


# --- The sample's frames -----------------------------------------------------

def read_matrix(path: str, n: int):
    with open(path) as f:
        values = [float(v) for v in f.read().split()]
    assert len(values) == n * n, path
    return [values[r * n:(r + 1) * n] for r in range(n)]


def multiply(a, b):
    return [[sum(a[r][k] * b[k][c] for k in range(4)) for c in range(4)] for r in range(4)]


def detections_by_frame():
    out = {}
    with open(os.path.join(SAMPLE, "detections.jsonl")) as f:
        for line in f:
            record = json.loads(line)
            out[record["frame"]] = record["detections"]
    return out


def protos(tmp: str):
    """The generated ingest_pb2 module (protoc into `tmp`)."""
    subprocess.run(["protoc", f"--proto_path={os.path.join(ROOT, 'proto')}", f"--python_out={tmp}",
                    "semmap/v1/types.proto", "semmap/v1/ingest.proto"], check=True)
    sys.path.insert(0, tmp)
    from semmap.v1 import ingest_pb2  # noqa: E402 - generated just now

    return ingest_pb2


def frame_request(ingest_pb2, index: int, encoding: str, scale: int, mask: bool = False) -> bytes:
    """An IngestRequest of the sample's frame `index`, every `scale`-th pixel."""
    K = read_matrix(os.path.join(SAMPLE, "camera-intrinsics.txt"), 3)
    T = multiply(read_matrix(os.path.join(SAMPLE, "map_from_world.txt"), 4),
                 read_matrix(os.path.join(SAMPLE, "frames", f"frame-{index:06d}.pose.txt"), 4))
    depth_path = os.path.join(SAMPLE, "frames", f"frame-{index:06d}.depth.png")
    full_w, full_h, full_rows = read_depth_png(depth_path)
    rows = [row[::scale] for row in full_rows[::scale]]
    w, h = len(rows[0]), len(rows)
    fx, fy, cx, cy = K[0][0] / scale, K[1][1] / scale, K[0][2] / scale, K[1][2] / scale

    request = ingest_pb2.IngestRequest()
    f = request.frame
    f.map = "kitchen"
    f.robot_id = "robot-1"
    f.sequence = index
    f.timestamp_s = index / 30.0  # 7-Scenes records at 30 Hz
    f.intrinsics.width, f.intrinsics.height = w, h
    f.intrinsics.fx, f.intrinsics.fy, f.intrinsics.cx, f.intrinsics.cy = fx, fy, cx, cy
    f.t_map_camera.extend(v for row in T for v in row)
    flat = [d for row in rows for d in row]
    if encoding == "png-adam7":
        f.depth.png_uint16_mm = write_png(rows, interlace=True)
    elif encoding == "png":
        if scale == 1:
            with open(depth_path, "rb") as png:
                f.depth.png_uint16_mm = png.read()
        else:
            f.depth.png_uint16_mm = write_png(rows)
    elif encoding == "uint16":
        f.depth.uint16_mm = struct.pack(f"<{len(flat)}H", *flat)
    elif encoding == "float32":
        f.depth.float32_m = struct.pack(f"<{len(flat)}f", *(d / 1000.0 for d in flat))
    elif encoding == "cloud":
        nan = float("nan")
        xyz = []
        for v, row in enumerate(rows):
            for u, d in enumerate(row):
                z = d / 1000.0
                xyz += [(u - cx) * z / fx, (v - cy) * z / fy, z] if 0 < d < 65535 else [nan, nan, nan]
        f.cloud.xyz_f32 = struct.pack(f"<{len(xyz)}f", *xyz)
    else:
        raise ValueError(encoding)
    for i, det in enumerate(detections_by_frame().get(index, [])):
        # Scaled boxes stay inside the image (validation allows half a pixel).
        u0, v0, u1, v1 = (min(c / scale, limit - 1) for c, limit in zip(det["bbox"], (w, h, w, h)))
        d = f.detections.add()
        d.label, d.score = det["label"], det["score"]
        d.box.u_min, d.box.v_min, d.box.u_max, d.box.v_max = u0, v0, u1, v1
        if mask and i == 0:
            d.mask = bytes(1 if u0 <= u <= u1 and v0 <= v <= v1 else 0 for v in range(h) for u in range(w))
    return request.SerializeToString()


# --- Corpora -----------------------------------------------------------------

HTTP_TARGETS = [
    "/healthz",
    "/v1/maps",
    "/v1/maps/default",
    "/v1/maps/default/objects",
    "/v1/maps/default/objects?label=cup,Mug&min_likelihood=0.5&limit=10&representations=polygon,obb",
    "/v1/maps/default/objects?box=0,0,1.5,1&seen_by=robot-1",
    "/v1/maps/default/objects?circle=0.3,0.3,0.5&id=1&id=2",
    "/v1/maps/default/objects?polygon=0,0,2,0,2,1,0,1&representations=point_cloud",
    "/v1/maps/default/objects/1?representations=centroids,z_range,likelihood",
    "/v1/maps/default/nearest?x=0.5&y=0.5&k=2&label=chair",
    "/v1/maps/default/near?label=cup&to=table&within=0.5",
    "/v1/maps/default/near?label=Book&to_id=1&within=2.5&limit=3",
    "/v1/maps/default/on?label=mug&support=table",
    "/v1/maps/default/on?support=1&representations=polygon",
    "/v1/maps/default/changes?after_version=0&label=Chair",
    "/v1/maps/default/changes?after_time=1700000000.5",
    "/v1/maps/default/events?after_version=3&label=cup",
    "/v1/maps/default/export",
    "/v1/maps/default/objects?label=%43offee+cup&access_token=secret-token-0123456789",
]

CONFIGS = {
    "deploy-semmapd.toml": None,  # deploy/semmapd.toml as it is
    "server.toml": '[server]\ngrpc_address = "127.0.0.1:0"\nhttp_address = "off"\nlog_level = "warn"\n'
                   'db_path = ""\nqueue_full_policy = "drop_oldest"\nmax_message_bytes = 1048576\n',
    "mapper.toml": "[mapper.preprocess]\nvoxel_leaf_m = 0.02\n\n[mapper.existence]\n"
                   "[mapper.existence.per_class.Chair]\nscale = 0.5\n\n"
                   '[mapper.existence.per_class."Coffee cup"]\nscale = 2.0\n',
    "labels.toml": '[labels]\nassociation_groups = [["Couch", "Chair"], ["Mug", "Cup"]]\n'
                   'support_classes = ["Table", "Counter"]\n\n[labels.synonyms]\ncup = ["Mug", "Coffee cup"]\n',
    "tokens.toml": '[server]\ngrpc_address = "0.0.0.0:50051"\n\n[auth.tokens]\n'
                   'dashboard = { token = "read-only-0123456789", roles = ["read"] }\n'
                   'robot = { token = "ingest-only-0123456789", roles = ["ingest", "read"] }\n',
    "query-limits.toml": "[query_limits]\nmax_labels = 8\nmax_ids = 100\nmax_region_vertices = 16\n"
                         "max_term_length = 32\n\n[on]\nmin_footprint_inside = 0.4\nmax_gap_m = 0.05\n",
    "flags": "\0--grpc\0127.0.0.1:0\0--http=off\0--log-level\0debug\0--mapper.preprocess.voxel_leaf_m=0.01\0"
             "--server.default_map=kitchen",
    "file-and-flags": '[server]\ndb_path = "maps.db"\n\0--db\0other.db\0--print-config\0--query_limits.max_ids=5',
}


def write(directory: str, name: str, data: bytes) -> None:
    os.makedirs(directory, exist_ok=True)
    with open(os.path.join(directory, name), "wb") as f:
        f.write(data)


def main() -> None:
    shutil.rmtree(CORPUS, ignore_errors=True)
    with tempfile.TemporaryDirectory() as tmp:
        ingest_pb2 = protos(tmp)
        frame_dir = os.path.join(CORPUS, "frame")
        write(frame_dir, "frame-000000-640x480-png", frame_request(ingest_pb2, 0, "png", 1))
        for index, encoding in zip(FRAMES, ["png", "uint16", "float32", "cloud"]):
            write(frame_dir, f"frame-{index:06d}-80x60-{encoding}", frame_request(ingest_pb2, index, encoding, SCALE))
        write(frame_dir, "frame-000064-80x60-png-mask", frame_request(ingest_pb2, 64, "png", SCALE, mask=True))
        write(frame_dir, "frame-000016-80x60-png-adam7", frame_request(ingest_pb2, 16, "png-adam7", SCALE))

    png_dir = os.path.join(CORPUS, "png_depth")
    _, _, full = read_depth_png(os.path.join(SAMPLE, "frames", "frame-000000.depth.png"))
    small = [row[::SCALE] for row in full[::SCALE]]
    crop = [row[200:264] for row in full[200:248]]  # 64x48 at full resolution: real edges and holes
    write(png_dir, "frame-000000-80x60.png", write_png(small))
    write(png_dir, "frame-000000-64x48-adam7.png", write_png(crop, interlace=True))
    ancillary = (chunk(b"gAMA", struct.pack(">I", 100000)) + chunk(b"sBIT", b"\x0d") +
                 chunk(b"tEXt", b"Software\0semmap fuzz seed"))
    write(png_dir, "frame-000000-80x60-ancillary.png", write_png(small, extra=ancillary))
    write(png_dir, "1x1.png", write_png([[1234]]))
    write(png_dir, "8bit-4x4.png", write_png([[v * 16 for v in range(4)]] * 4, bit_depth=8))

    http_dir = os.path.join(CORPUS, "http_query")
    for i, target in enumerate(HTTP_TARGETS):
        write(http_dir, f"target-{i:02d}", target.encode())

    config_dir = os.path.join(CORPUS, "config")
    for name, text in CONFIGS.items():
        if text is None:
            with open(os.path.join(ROOT, "deploy", "semmapd.toml"), "rb") as f:
                data = f.read()
        else:
            data = text.encode()
        write(config_dir, name, data)

    total = sum(os.path.getsize(os.path.join(d, f)) for d, _, files in os.walk(CORPUS) for f in files)
    print(f"make_corpus: wrote {CORPUS} ({total} bytes)")


if __name__ == "__main__":
    main()
