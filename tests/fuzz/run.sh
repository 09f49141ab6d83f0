#!/usr/bin/env bash
# Builds the libFuzzer targets (clang, ASan + UBSan, in build-fuzz/) and runs
# each for a while; exits non-zero if any of them finds a crash, a sanitizer
# report, a failed property, a leak, a timeout or an out-of-memory input.
#   tests/fuzz/run.sh            60 s per target
#   tests/fuzz/run.sh 300        300 s per target
#   FUZZ_BUILD_DIR=dir tests/fuzz/run.sh   build somewhere else (default: build-fuzz/)
#   FUZZ_TARGETS="frame config" tests/fuzz/run.sh   only these targets
# Each target starts from its seed corpus (tests/fuzz/corpus/<target>/,
# written by tests/fuzz/make_corpus.py) plus what earlier runs found
# (build-fuzz/corpus/<target>/, kept between runs, never committed).
# A failing input is kept as build-fuzz/artifacts/<target>/crash-*
# (or leak-*, timeout-*, oom-*); the log is build-fuzz/logs/<target>.log.
# Reproduce one with: build-fuzz/tests/fuzz/semmap_fuzz_<target> FILE
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
seconds=${1:-60}
build=${FUZZ_BUILD_DIR:-$root/build-fuzz}
targets=(${FUZZ_TARGETS:-frame png_depth http_query config})

# Largest input per target: a full 640x480 PNG frame is ~90 kB; a request
# target beyond 4 kB is refused by the HTTP server's header limit anyway.
declare -A max_len=([frame]=131072 [png_depth]=16384 [http_query]=4096 [config]=16384)
# Seconds one input may take before it counts as a hang (a 640x480 PNG frame
# decodes in well under a second with the sanitizers).
timeout_s=10

export CCACHE_BASEDIR=$root
mkdir -p "$build"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=None \
  -DCMAKE_C_COMPILER=clang-14 -DCMAKE_CXX_COMPILER=clang++-14 \
  -DSEMMAP_FUZZ=ON -DSEMMAP_BUILD_TESTS=OFF > "$build/configure.log" 2>&1 ||
  { cat "$build/configure.log"; exit 1; }
cmake --build "$build" -j2 --target fuzz
# The transport files the fuzzers leave out, compiled too: clang's
# thread-safety analysis (-Werror=thread-safety) then covers all of server/.
cmake --build "$build" -j2 --target server/CMakeFiles/semmap_server.dir/services.cpp.o \
  server/CMakeFiles/semmap_server.dir/grpc_server.cpp.o server/CMakeFiles/semmap_server.dir/http_server.cpp.o

export ASAN_OPTIONS=${ASAN_OPTIONS:-abort_on_error=1:detect_leaks=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
failures=0
for t in "${targets[@]}"; do
  [[ -n ${max_len[$t]:-} ]] || { echo "fuzz: unknown target '$t'" >&2; exit 2; }
  mkdir -p "$build/corpus/$t" "$build/artifacts/$t" "$build/logs"
  log=$build/logs/$t.log
  status=0
  # The first directory receives new inputs; the seeds are only read.
  "$build/tests/fuzz/semmap_fuzz_$t" -max_total_time="$seconds" -max_len="${max_len[$t]}" -timeout="$timeout_s" \
    -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="$build/artifacts/$t/" \
    "$build/corpus/$t" "$root/tests/fuzz/corpus/$t" > "$log" 2>&1 || status=$?
  # (|| true: a run that stopped early may lack a figure, then shown as "?")
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | cut -d' ' -f2 || true)
  seed=$(sed -n 's/^INFO: Seed: //p' "$log" | head -1)
  if ((status == 0)); then
    result=ok
  else
    failures=$((failures + 1))
    artifact=$(sed -n 's/.*Test unit written to \(.*\)/\1/p' "$log" | tail -1)
    result="FAILED (exit $status; ${artifact:-see $log})"
  fi
  printf 'fuzz %-10s %4ss  %9s execs  %6s exec/s  cov %5s  seed %-10s  %s\n' "$t" "$seconds" "${execs:-?}" \
    "${rate:-?}" "${cov:-?}" "${seed:-?}" "$result"
  if ((status != 0)); then
    grep -m1 -A14 -E '^==[0-9]+==ERROR|runtime error|property failed|ERROR: libFuzzer' "$log" || tail -30 "$log"
  fi
done
# The plain closing line CI reads.
echo "fuzz: $((${#targets[@]} - failures)) passed, $failures failed"
((failures == 0))
