#!/usr/bin/env bash
# End-to-end test of the web dashboard: starts semmapd (gRPC and HTTP on free loopback
# ports, a fresh database in OUT_DIR), opens the dashboard in headless Chromium, replays the
# sample into the server while the page is open, and checks the page against the HTTP API
# (dashboard_test.mjs says what exactly). Then the same against a semmapd with tokens and
# TLS (dashboard_secure_test.mjs). Screenshots and semmapd's logs go to OUT_DIR.
#
#   tests/web/run_dashboard_test.sh SEMMAPD SEMMAPCTL SAMPLE_DIR OUT_DIR
#
# Needs node, npm and /usr/bin/chromium (Debian: apt-get install nodejs npm chromium);
# installs playwright-core from package-lock.json into tests/web/node_modules when missing.
set -euo pipefail

fail() {
  echo "dashboard_e2e: FAIL: $*" >&2
  exit 1
}

[[ $# -eq 4 ]] || fail "usage: $0 SEMMAPD SEMMAPCTL SAMPLE_DIR OUT_DIR"
semmapd=$1
semmapctl=$2
sample=$3
out=$4
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)

[[ -x $semmapd ]] || fail "semmapd not found or not executable: $semmapd"
[[ -x $semmapctl ]] || fail "semmapctl not found or not executable: $semmapctl"
[[ -d $sample/frames ]] || fail "no sample dataset at $sample (expected $sample/frames)"
command -v node > /dev/null || fail "node is not installed (Debian: apt-get install nodejs)"
command -v npm > /dev/null || fail "npm is not installed (Debian: apt-get install npm)"
[[ -x /usr/bin/chromium ]] || fail "/usr/bin/chromium is not installed (Debian: apt-get install chromium)"

# npm trusts only its own certificate bundle by default; use the system's too,
# so that a registry reached through a proxy with a local CA (installed with
# update-ca-certificates) works.
if [[ -z ${NODE_EXTRA_CA_CERTS:-} && -f /etc/ssl/certs/ca-certificates.crt ]]; then
  export NODE_EXTRA_CA_CERTS=/etc/ssl/certs/ca-certificates.crt
fi

# npm ci leaves node_modules/.package-lock.json; a lock file newer than it means the
# dependencies changed since the last install.
if [[ ! -f $here/node_modules/.package-lock.json || $here/package-lock.json -nt $here/node_modules/.package-lock.json ]]; then
  echo "dashboard_e2e: installing the test's npm dependencies (npm ci in $here)"
  (cd "$here" && npm ci --no-audit --no-fund) || fail "npm ci failed in $here"
fi

mkdir -p "$out"
rm -f "$out"/semmap.db "$out"/semmap.db-wal "$out"/semmap.db-shm "$out"/*.png
log=$out/semmapd.log

source "$here/../support/semmapd.sh"
start_semmapd "$log" --grpc 127.0.0.1:0 --http 127.0.0.1:0 --db "$out/semmap.db" || fail "semmapd did not start"
grpc_address=$semmapd_grpc http_address=$semmapd_http
stop_semmapd() {
  if kill -0 "$semmapd_pid" 2> /dev/null; then
    kill -TERM "$semmapd_pid"
    wait "$semmapd_pid" || true
  fi
}
trap stop_semmapd EXIT
trap 'exit 143' TERM INT  # so that a killed test still stops semmapd (the EXIT trap)
[[ -n $http_address && $http_address != off ]] || fail "semmapd's log names no HTTP address (see $log)"
echo "dashboard_e2e: semmapd pid $semmapd_pid, grpc=$grpc_address http=$http_address, log $log"

status=0
node "$here/dashboard_test.mjs" --url "http://$http_address/" --grpc "$grpc_address" \
  --semmapctl "$semmapctl" --sample "$sample" --out "$out" || status=$?
if [[ $status -ne 0 ]]; then
  echo "dashboard_e2e: the last lines of semmapd's log ($log):" >&2
  tail -n 15 "$log" >&2
  exit "$status"
fi
stop_semmapd

# A semmapd with access control and TLS: tokens in a config file, certificates made for the run.
"$here/../support/make_test_certs.sh" "$out/certs"
read_token=dashboard-read-0123456789
ingest_token=robot-ingest-0123456789
cat > "$out/secure.toml" << EOF
[auth.tokens]
dashboard = { token = "$read_token", roles = ["read"] }
robot = { token = "$ingest_token", roles = ["ingest"] }

[tls]
cert_file = "$out/certs/server.pem"
key_file = "$out/certs/server.key"
EOF
rm -f "$out"/secure.db "$out"/secure.db-wal "$out"/secure.db-shm
log=$out/semmapd-secure.log
start_semmapd "$log" --config "$out/secure.toml" --grpc 127.0.0.1:0 --http 127.0.0.1:0 --db "$out/secure.db" ||
  fail "semmapd with tokens and TLS did not start (see $log)"
echo "dashboard_e2e: secure semmapd pid $semmapd_pid, grpc=$semmapd_grpc https=$semmapd_http, log $log"
node "$here/dashboard_secure_test.mjs" --url "https://$semmapd_http/" --grpc "$semmapd_grpc" \
  --semmapctl "$semmapctl" --sample "$sample" --ca "$out/certs/ca.pem" \
  --read-token "$read_token" --ingest-token "$ingest_token" --out "$out" || status=$?
if [[ $status -ne 0 ]]; then
  echo "dashboard_e2e: the last lines of semmapd's log ($log):" >&2
  tail -n 15 "$log" >&2
fi
exit "$status"
