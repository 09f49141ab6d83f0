#!/usr/bin/env bash
# A throwaway PostgreSQL cluster for the tests: initdb into DIR, the server
# listening only on a Unix socket in DIR, run as the postgres user when
# started as root (PostgreSQL refuses to run as root).
#   tests/support/pg_cluster.sh start DIR   prints the URL of its database
#   tests/support/pg_cluster.sh stop DIR
# Fails, saying why, if PostgreSQL cannot start.
set -euo pipefail
action=${1:?start or stop}
dir=${2:?the cluster directory}
bin=$(ls -d /usr/lib/postgresql/*/bin 2> /dev/null | sort -V | tail -1)
[[ -x $bin/initdb ]] || { echo "pg_cluster: no PostgreSQL server found (deploy/install-deps.sh installs it)" >&2; exit 1; }
as_owner() {
  if ((EUID == 0)); then runuser -u postgres -- "$@"; else "$@"; fi
}
case $action in
  start)
    mkdir -p "$dir"
    ((EUID == 0)) && chown postgres: "$dir"
    if [[ ! -f $dir/data/PG_VERSION ]]; then
      as_owner "$bin/initdb" -D "$dir/data" -A trust -U postgres -E UTF8 --locale=C.UTF-8 > "$dir/initdb.log" 2>&1 ||
        { echo "pg_cluster: initdb failed:" >&2; cat "$dir/initdb.log" >&2; exit 1; }
    fi
    if ! as_owner "$bin/pg_ctl" -D "$dir/data" -l "$dir/server.log" -w -t 60 \
        -o "-c listen_addresses='' -c unix_socket_directories='$dir' -c max_connections=200" start > /dev/null; then
      echo "pg_cluster: the server did not start:" >&2
      tail -20 "$dir/server.log" >&2
      exit 1
    fi
    echo "postgresql:///postgres?host=$dir&user=postgres"
    ;;
  stop)
    [[ -f $dir/data/postmaster.pid ]] && as_owner "$bin/pg_ctl" -D "$dir/data" -m fast -w stop > /dev/null
    ;;
  *)
    echo "pg_cluster: start or stop, not $action" >&2
    exit 2
    ;;
esac
