#!/usr/bin/env bash
# Two robots, one map, on real data: the redkitchen sequence split into two
# interleaved halves (robot-a: frames 0, 2, 4, ...; robot-b: 1, 3, 5, ...)
# streamed concurrently into one map scores within a small tolerance of the
# single-stream map, and every object's provenance lists both robots where
# both saw it.
set -euo pipefail
semmapd=$1 ctl=$2 data=$3 out=$4
source "$(dirname "$0")/../support/semmapd.sh"
rm -rf "$out" && mkdir -p "$out"
[[ -d $data ]] || { echo "the full redkitchen set is expected at $data (../shared beside the checkout)" >&2; exit 1; }

# The single-stream map, as the offline replay builds it.
"$ctl" replay "$data" --offline --save "$out/single.geojson" --quiet > "$out/single.txt"
"$ctl" eval --gt "$data/ground_truth.json" --map "$out/single.geojson" --json > "$out/single-eval.json"

start_semmapd "$out/semmapd.log" --grpc 127.0.0.1:0 --http off --db "$out/semmap.db"
pid=$semmapd_pid server=$semmapd_grpc
trap 'kill $pid 2>/dev/null || true' EXIT
c() { "$ctl" --server "$server" --map shared "$@"; }

c replay "$data" --robot robot-a --every 2 --quiet > "$out/replay-a.txt" &
robot_a=$!
c replay "$data" --robot robot-b --first 1 --every 2 --quiet > "$out/replay-b.txt" &
robot_b=$!
wait $robot_a
wait $robot_b
cat "$out/replay-a.txt" "$out/replay-b.txt"
grep -q "250 applied, 0 rejected" "$out/replay-a.txt"
grep -q "250 applied, 0 rejected" "$out/replay-b.txt"

c export --out "$out/split.geojson" > /dev/null
"$ctl" eval --gt "$data/ground_truth.json" --map "$out/split.geojson" --json > "$out/split-eval.json"
c objects --json > "$out/objects.json"
c robots --json > "$out/robots.json"

/usr/bin/python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
single = json.load(open(f"{out}/single-eval.json"))
split = json.load(open(f"{out}/split-eval.json"))
iou = lambda e: e["polygon"]["iou"]["mean"]
print(f"single stream: TP {single['tp']} FP {single['fp']} IoU {iou(single):.3f}")
print(f"two robots:    TP {split['tp']} FP {split['fp']} IoU {iou(split):.3f}")
# Frames arrive from two streams in an order set by timing, so the map is not
# bit-identical; it must be as good within a small tolerance. Objects near
# the 0.5 IoU of a TP flip with the order (nine runs: TP 14-16 against 16,
# the keyboard 0.40-0.90, book_1 0.49-0.51), so TP may differ by two.
assert split["tp"] >= single["tp"] - 2, "true positives dropped"
assert split["fp"] <= single["fp"] + 3, "false positives grew"
assert iou(split) >= iou(single) - 0.05, "footprints got worse"

robots = {r["robot_id"]: r for r in json.load(open(f"{out}/robots.json"))}
assert set(robots) == {"robot-a", "robot-b"}, robots
for r in robots.values():
    assert int(r["frames_applied"]) == 250 and int(r["frames_rejected"]) == 0, r

objects = json.load(open(f"{out}/objects.json"))
both = 0
for o in objects:
    seen = {s["robot_id"]: s for s in o["seen_by"]}
    assert set(seen) <= {"robot-a", "robot-b"}, o["seen_by"]
    # Per-robot counts add up to the total, up to rounding: a split-off part
    # gets each robot's share (rounded, at least one), and parts may split and
    # merge back several times.
    total, expected = sum(int(s["observations"]) for s in seen.values()), int(o["total_observations"])
    assert abs(total - expected) <= max(2 * len(seen), 0.05 * expected), (o["id"], total, expected)
    # Consecutive frames alternate robots: an object observed this often was
    # in view of both.
    if int(o["total_observations"]) >= 10:
        assert set(seen) == {"robot-a", "robot-b"}, (o["id"], o["label"], o["seen_by"])
    both += len(seen) == 2
assert both >= len(objects) // 2, f"only {both} of {len(objects)} objects list both robots"
print(f"{both} of {len(objects)} objects were seen by both robots")
PY
echo "two robots ok"
