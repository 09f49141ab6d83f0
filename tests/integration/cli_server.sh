#!/usr/bin/env bash
# semmapd + semmapctl as a user runs them: start the server on a free
# loopback port, replay the bundled sample over gRPC, ask questions, watch,
# export and eval; bad configs and bad requests fail with a clear message.
set -euo pipefail
semmapd=$1 ctl=$2 data=$3 out=$4
source "$(dirname "$0")/../support/semmapd.sh"
rm -rf "$out" && mkdir -p "$out"

expect_fail() {  # expect_fail CODE PATTERN COMMAND...: exit code CODE and PATTERN on stderr
  local code=$1 pattern=$2
  shift 2
  set +e
  "$@" > "$out/fail.out" 2> "$out/fail.err"
  local rc=$?
  set -e
  if [[ $rc -ne $code ]] || ! grep -q -- "$pattern" "$out/fail.err"; then
    echo "expected exit $code and '$pattern' from: $*; got $rc:" >&2
    cat "$out/fail.err" >&2
    exit 1
  fi
}

# Start-up: version, help, config errors name the field, --print-config round-trips.
# (Outputs go to files before grep: `grep -q` in a pipe may end the writer
# with SIGPIPE, which pipefail turns into a failure.)
"$semmapd" --version > "$out/version.txt" && grep -q "^semmapd [0-9]" "$out/version.txt"
"$semmapd" --help > "$out/help.txt" && grep -q -- "--mapper.preprocess.voxel_leaf_m" "$out/help.txt"
printf '[mapper.preprocess]\nvoxel_leaf_m = "abc"\n' > "$out/bad.toml"
expect_fail 2 "mapper.preprocess.voxel_leaf_m" "$semmapd" --config "$out/bad.toml"
expect_fail 2 "server.queue_capacity" "$semmapd" --server.queue_capacity=0
expect_fail 2 "port" "$semmapd" --grpc 127.0.0.1:99999
printf 'not a database, just text that is long enough to be read as a header ...........' > "$out/corrupt.db"
expect_fail 1 "not a semmap database or is damaged" "$semmapd" --grpc 127.0.0.1:0 --http off --db "$out/corrupt.db"
"$semmapd" --print-config --mapper.clustering.min_points=30 > "$out/semmapd.toml"
"$semmapd" --config "$out/semmapd.toml" --print-config > "$out/semmapd-2.toml"
grep -q "min_points = 30" "$out/semmapd-2.toml"

start_semmapd "$out/semmapd.log" --grpc 127.0.0.1:0 --http 127.0.0.1:0 --db "$out/semmap.db" --log-level debug
pid=$semmapd_pid server=$semmapd_grpc
trap 'kill $pid 2>/dev/null || true' EXIT
c() { "$ctl" --server "$server" "$@"; }
c maps > "$out/maps.txt" && grep -q "^default" "$out/maps.txt"
grep -q "CLOUDS" "$out/maps.txt" && grep -q "^default .* ready  -$" "$out/maps.txt"  # a local map: no georeference

# A watcher started before the replay sees the first objects being created,
# and a standing query the two mugs the sample puts on the table.
c watch --count 3 > "$out/watch.txt" &
watcher=$!
c watch --on Table --label Mug --count 2 > "$out/watch-on.txt" &
on_watcher=$!
for _ in $(seq 600); do c subscriptions > "$out/subscriptions.txt"; grep -q "^Mug-on-Table" "$out/subscriptions.txt" && break; sleep 0.1; done
grep -q "^Mug-on-Table" "$out/subscriptions.txt" || { echo "watch --on never created its subscription" >&2; exit 1; }
c replay "$data" --robot cli-robot --quiet | tee "$out/replay.txt"
grep -q "63 applied, 0 rejected" "$out/replay.txt"
wait $watcher
[[ $(grep -c "CREATED" "$out/watch.txt") -ge 1 ]]
grep -q "by cli-robot" "$out/watch.txt"
if ! timeout 120 tail --pid=$on_watcher -f /dev/null; then
  echo "watch --on did not end after its 2 events; it printed:" >&2 && cat "$out/watch-on.txt" >&2 && exit 1
fi
wait $on_watcher
grep -q "^subscription 'Mug-on-Table'" "$out/watch-on.txt"
[[ $(grep -Ec "ENTER .* Mug .* with [0-9]+ Table  by cli-robot" "$out/watch-on.txt") -eq 2 ]]
c subscriptions > "$out/subscriptions.txt" && grep -Eq "^Mug-on-Table +on +2 " "$out/subscriptions.txt"
# The same command again is the same subscription: it resumes from version 0
# with both events, and --inside lists what is on the table now.
c watch --on Table --label Mug --after-version 0 --count 2 --json > "$out/watch-again.ndjson"
/usr/bin/python3 - "$out/watch-again.ndjson" <<'PY'
import json, sys
events = [json.loads(line) for line in open(sys.argv[1])]
assert [e["kind"] for e in events] == ["SYNCED", "ENTER", "ENTER"], events
assert all(e["subscription"] == "Mug-on-Table" for e in events)
PY
c watch --subscription Mug-on-Table --inside --count 2 > "$out/inside.txt"
[[ $(grep -c "INSIDE" "$out/inside.txt") -eq 2 ]]
expect_fail 2 "are for watch --on" c watch --label Mug --within 1
expect_fail 2 "give one of --on" c watch --on Table --near Box --within 1
expect_fail 2 "takes no --on" c watch --subscription Mug-on-Table --on Table
expect_fail 1 "no subscription 'nope'" c watch --subscription nope
c unsubscribe Mug-on-Table > /dev/null
c subscriptions > "$out/subscriptions.txt" && ! grep -q "Mug-on-Table" "$out/subscriptions.txt"

# Questions a planner asks, as tables and as JSON.
c objects > "$out/objects.txt" && tail -1 "$out/objects.txt" | grep -Eq "^[0-9]+ objects"
c objects --json > "$out/objects-1.json"
c objects --json > "$out/objects-2.json"
cmp "$out/objects-1.json" "$out/objects-2.json"  # the same state prints the same text
/usr/bin/python3 - "$out/objects-1.json" <<'PY'
import json, sys
objects = json.load(open(sys.argv[1]))
assert objects, "no objects"
ids = [int(o["id"]) for o in objects]
assert ids == sorted(ids), "objects --json is sorted by id"
for o in objects:
    for key in ("label", "footprint", "obb", "centroid_2d", "centroid_3d", "z_range", "likelihood"):
        assert key in o, key
    assert "cloud" not in o
PY
# Tentative objects only when asked for, in objects and in the change log alike.
c objects --include-tentative --json > "$out/all-objects.json"
c changes --after-version 0 --json > "$out/changes.json"
c changes --after-version 0 --include-tentative --json > "$out/all-changes.json"
/usr/bin/python3 - "$out/objects-1.json" "$out/all-objects.json" "$out/changes.json" "$out/all-changes.json" <<'PY'
import json, sys
confirmed, everything = (json.load(open(p)) for p in sys.argv[1:3])
changes, all_changes = (json.load(open(p)) for p in sys.argv[3:5])  # one JSON array each
assert len(everything) > len(confirmed), "the sample leaves tentative objects"
assert all(o.get("confirmed") for o in confirmed) and not all(o.get("confirmed") for o in everything)
assert 0 < len(changes) < len(all_changes)
assert all(e["object"].get("confirmed") for e in changes if "object" in e)
PY
c near cup --to box --within 0.5 > "$out/near.txt" && grep -q "^Mug [0-9]* near Box" "$out/near.txt"
table=$(c objects --label table --json | /usr/bin/python3 -c "import json,sys; print(json.load(sys.stdin)[0]['id'])")
c on --support "$table" > "$out/on.txt" && grep -q " on Table $table" "$out/on.txt"
c nearest chair --x 0 --y 0 -k 2 --json | /usr/bin/python3 -c "
import json, sys
n = json.load(sys.stdin)['neighbours']
assert len(n) == 2 and all(x['object']['label'] == 'Chair' for x in n), n
assert n[0]['distance_m'] <= n[1]['distance_m']"
# The API's filters from the command line: a likelihood floor on nearest,
# near and on (both sides), and regions with their test on objects.
c nearest chair --x 0 --y 0 -k 10 --min-likelihood 0.99 --json > "$out/nearest-likely.json"
c near cup --to box --within 0.5 --min-likelihood 0.99 --json > "$out/near-likely.json"
c on --support "$table" --min-likelihood 0.99 --json > "$out/on-likely.json"
c objects --json --box -10,-10,10,10 > "$out/in-box.json"
c objects --json --circle 0,0,0.01 > "$out/in-circle.json"
c objects --json --polygon -10,-10,10,-10,10,10 --region-test intersects > "$out/in-polygon.json"
c objects --json --box -10,-10,10,10 --region-test within > "$out/within-box.json"
/usr/bin/python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
load = lambda name: json.load(open(f"{out}/{name}"))
everything = load("objects-1.json")
for o in (x["object"] for x in load("nearest-likely.json")["neighbours"]):
    assert o["likelihood"]["value"] >= 0.99, o
for p in load("near-likely.json")["pairs"] + load("on-likely.json")["pairs"]:
    assert p["subject"]["likelihood"]["value"] >= 0.99 and p["reference"]["likelihood"]["value"] >= 0.99, p
assert len(load("in-box.json")) == len(everything), "every object's centroid is within 10 m"
assert len(load("within-box.json")) == len(everything)
assert load("in-circle.json") == [] or len(load("in-circle.json")) < len(everything)
assert 0 < len(load("in-polygon.json")) <= len(everything)
PY
expect_fail 2 "--box: expected 4 comma-separated numbers" c objects --box 1,2
expect_fail 2 "give at most one region" c objects --box 0,0,1,1 --circle 0,0,1
expect_fail 2 "--region-test: give a region too" c objects --region-test within
c robots > "$out/robots.txt"
grep -Eq "^cli-robot +63 +0 +[0-9.]+ +-$" "$out/robots.txt"  # the sample's timestamps are no Unix time: no lag
c get "$table" > "$out/get.txt" && grep -q "footprint:" "$out/get.txt"
expect_fail 1 "object 999999 is not in map 'default'" c get 999999
expect_fail 1 "map 'attic' does not exist" c objects --map attic
expect_fail 2 "min_likelihood" c objects --min-likelihood 2

# Export from the server, score it offline.
c export --out "$out/map.geojson" > "$out/export.txt" && grep -q "exported map at version" "$out/export.txt"
"$ctl" eval --gt "$data/ground_truth.json" --map "$out/map.geojson" --json > "$out/eval.json"
/usr/bin/python3 -c "import json; e = json.load(open('$out/eval.json')); assert e['tp'] >= 6, e"

# Placed on the Earth, the map exports WGS84 (and metres on request); eval
# scores either the same.
c georeference default --origin 48.137154,11.576124,519.25 --heading 30.5 > "$out/geo.txt"
grep -q "map 'default' georeference 48.1371540,11.5761240,519.25@30.5" "$out/geo.txt"
c maps > "$out/maps-geo.txt" && grep -Eq "^default .* 48\.1371540,11\.5761240,519\.25@30\.5$" "$out/maps-geo.txt"
c export --out "$out/map-wgs84.geojson" | grep -q "(WGS84 longitude/latitude)"
c export --out "$out/map-local.geojson" --local-frame | grep -q "(map-frame metres)"
cmp "$out/map.geojson" "$out/map-local.geojson"
"$ctl" eval --gt "$data/ground_truth.json" --map "$out/map-wgs84.geojson" --json > "$out/eval-wgs84.json"
/usr/bin/python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
local, wgs84 = (json.load(open(f"{out}/{n}")) for n in ("eval.json", "eval-wgs84.json"))
assert (local["tp"], local["fp"]) == (wgs84["tp"], wgs84["fp"]), (local, wgs84)
assert abs(local["polygon"]["iou"]["mean"] - wgs84["polygon"]["iou"]["mean"]) < 1e-6
assert json.load(open(f"{out}/map-wgs84.geojson"))["frame"] == "WGS84"
PY
expect_fail 2 "--origin: expected LAT,LON or LAT,LON,ALT" c georeference default --origin 48.1
expect_fail 2 "georeference.latitude_deg must be in .-90, 90. (got 95)" c georeference default --origin 95,11
expect_fail 2 "give --origin LAT,LON.,ALT. .--heading DEG., or --clear" c georeference default
c georeference default --clear | grep -q "removed: a local map"
c export --out "$out/map-again.geojson" && cmp "$out/map.geojson" "$out/map-again.geojson"

# An online backup of the database serves the same map.
c export --format sqlite --out "$out/backup.db" > "$out/backup.txt" && grep -q "backed up" "$out/backup.txt"
start_semmapd "$out/semmapd-backup.log" --grpc 127.0.0.1:0 --http off --db "$out/backup.db"
backup_pid=$semmapd_pid backup_server=$semmapd_grpc
"$ctl" --server "$backup_server" objects --json > "$out/objects-backup.json"
kill -TERM $backup_pid && wait $backup_pid
cmp "$out/objects-1.json" "$out/objects-backup.json"

# Maps can be created and deleted.
c create-map lab --origin -33.8568,151.2153 --heading 251 > "$out/create.txt" && grep -q "created lab" "$out/create.txt"
c maps | grep -Eq "^lab .* -33\.8568000,151\.2153000,0\.00@251\.0$"
expect_fail 1 "already exists" c create-map lab
c delete-map lab > "$out/delete.txt" && grep -q "deleted lab" "$out/delete.txt"

kill -TERM $pid
wait $pid
trap - EXIT
grep -q "shutdown complete" "$out/semmapd.log"
echo "cli_server: ok ($(wc -l < "$out/objects.txt") lines of objects, eval TP $(/usr/bin/python3 -c "import json; print(json.load(open('$out/eval.json'))['tp'])"))"
