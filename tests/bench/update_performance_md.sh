#!/usr/bin/env bash
# Regenerates docs/PERFORMANCE.md: runs every semmap-bench subcommand with
# --json and renders the results, the machine and the exact commands
# (tests/bench/performance_md.py). The file is generated: do not edit it by
# hand, rerun this.
#
# Usage: tests/bench/update_performance_md.sh [--build DIR] [--frames N] [--data DIR] [--out FILE] [--quick]
#                                            [--results DIR]
#   --build DIR   build directory holding tests/bench/semmap-bench and server/semmapd (default: build)
#   --frames N    frames for `frame` (default: all of the dataset)
#   --data DIR    dataset for `frame`, `ingest` and `reload` (default: semmap-bench's, ../shared/data/redkitchen)
#   --out FILE    where to write (default: docs/PERFORMANCE.md)
#   --quick       tiny inputs (about a minute), to check the script itself; not figures to publish
#   --results DIR keep the JSON results in DIR (re-render with tests/bench/performance_md.py DIR)
# Every other setting is semmap-bench's default, so the commands in the file
# reproduce the figures.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
build="build"
frames=""
data=""
out="docs/PERFORMANCE.md"
quick=""
keep=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --build) build="$2"; shift 2 ;;
    --frames) frames="$2"; shift 2 ;;
    --data) data="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --quick) quick=1; shift ;;
    --results) keep="$2"; shift 2 ;;
    -h|--help) awk 'NR > 1 && /^#/ {sub(/^# ?/, ""); print; next} NR > 1 {exit}' "${BASH_SOURCE[0]}"; exit 0 ;;
    *) echo "update_performance_md.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done

cd "$repo"
bench="$build/tests/bench/semmap-bench"
if [[ ! -x "$bench" ]]; then
  echo "update_performance_md.sh: $bench not found; build it first:" >&2
  echo "  cmake --build $build --target semmap-bench semmapd" >&2
  exit 1
fi

if [[ -n "$keep" ]]; then
  mkdir -p "$keep"
  results="$(cd "$keep" && pwd)"
else
  results="$(mktemp -d "${TMPDIR:-/tmp}/semmap-performance-XXXXXX")"
fi
pg_dir=""
cleanup() {
  [[ -n "$pg_dir" ]] && { tests/support/pg_cluster.sh stop "$pg_dir" || true; rm -rf "$pg_dir"; }
  [[ -z "$keep" ]] && rm -rf "$results"
  return 0
}
trap cleanup EXIT

frame_args=(frame)
[[ -n "$data" ]] && frame_args+=(--data "$data")
[[ -n "$frames" ]] && frame_args+=(--frames "$frames")
ingest_args=(ingest)
[[ -n "$data" ]] && ingest_args+=(--data "$data")
query_args=(query)
reload_args=(reload)
[[ -n "$data" ]] && reload_args+=(--data "$data")
subscription_args=(subscriptions)
[[ -n "$data" ]] && subscription_args+=(--data "$data")
fleet_args=(fleet)
[[ -n "$data" ]] && fleet_args+=(--data "$data")
if [[ -n "$quick" ]]; then
  [[ -z "$frames" ]] && frame_args+=(--frames 5)
  ingest_args+=(--frames 4)
  fleet_args+=(--frames 10 --kills 2)
  query_args+=(--objects 1000 --seconds 0.5)
  reload_args+=(--objects 1000)
  subscription_args+=(--frames 5)
fi

# The PostgreSQL runs use a throwaway cluster (tests/support/pg_cluster.sh),
# a fresh schema each.
pg_dir="$(mktemp -d "${TMPDIR:-/tmp}/semmap-bench-pg-XXXXXX")"
pg_url="$(tests/support/pg_cluster.sh start "$pg_dir")"
pg_schema() {
  psql "$pg_url" -qc "CREATE SCHEMA $1" > /dev/null
  echo "$pg_url&options=-csearch_path%3D$1"
}

# name, then the semmap-bench arguments; run in this order (the quick ones
# last, so a slow frame run does not shift their machine state).
run() {
  local name="$1"; shift
  local started ended
  echo "update_performance_md.sh: $bench $* --json" >&2
  started=$(date +%s.%N)
  "$bench" "$@" --json > "$results/$name.json"
  ended=$(date +%s.%N)
  printf '{"command": "%s", "seconds": %s}\n' "$bench $* --json" "$(awk "BEGIN {printf \"%.1f\", $ended - $started}")" \
    > "$results/$name.run.json"
}

load_before="$(cut -d' ' -f1-3 /proc/loadavg)"
started_at="$(date -u '+%Y-%m-%d %H:%M UTC')"
# The sources as the run starts (the binaries should have been built from them).
commit="$(git rev-parse --short HEAD 2>/dev/null || echo unknown)$(git diff --quiet HEAD 2>/dev/null || echo ' (with uncommitted changes)')"
run frame "${frame_args[@]}"
# The same frames with freed memory kept in the process: how much of each
# stage is page faults of buffers re-allocated every frame.
run frame_retained "${frame_args[@]}" --retain-freed-memory --seeds 0
run ingest "${ingest_args[@]}"
run ingest_shared "${ingest_args[@]}" --shared-map
run ingest_postgres "${ingest_args[@]}" --db "$(pg_schema bench_ingest)"
run ingest_postgres_shared "${ingest_args[@]}" --shared-map --db "$(pg_schema bench_ingest_shared)"
run fleet "${fleet_args[@]}" --db "$(pg_schema bench_fleet)"
run query "${query_args[@]}"
run reload "${reload_args[@]}"
run subscriptions "${subscription_args[@]}"
load_after="$(cut -d' ' -f1-3 /proc/loadavg)"

cat > "$results/machine.json" <<EOF
{
  "cpu": "$(grep -m1 '^model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//')",
  "cores": $(nproc),
  "memory": "$(awk '/^MemTotal/ {printf "%.1f GiB", $2 / 1048576}' /proc/meminfo)",
  "kernel": "$(uname -srm)",
  "os": "$(. /etc/os-release 2>/dev/null && echo "${PRETTY_NAME:-unknown}")",
  "build_type": "$(grep -m1 '^CMAKE_BUILD_TYPE:' "$build/CMakeCache.txt" 2>/dev/null | cut -d= -f2)",
  "commit": "$commit",
  "started": "$started_at",
  "load_before": "$load_before",
  "load_after": "$load_after",
  "quick": $( [[ -n "$quick" ]] && echo true || echo false),
  "script": "tests/bench/update_performance_md.sh --build $build$( [[ -n "$frames" ]] && echo " --frames $frames")$( [[ -n "$data" ]] && echo " --data $data")$( [[ -n "$quick" ]] && echo " --quick")"
}
EOF

mkdir -p "$(dirname "$out")"
/usr/bin/python3 "$repo/tests/bench/performance_md.py" "$results" > "$out.tmp"
mv "$out.tmp" "$out"
echo "update_performance_md.sh: wrote $out" >&2
