#!/usr/bin/env bash
# Start a throw-away PostgreSQL server on loopback for the tuning tests; prints its URL on stdout.
# Usage: url=$(bash .ci/postgres.sh start DIR [PORT]); ...; bash .ci/postgres.sh stop DIR
# Without PORT a free loopback port is picked.
set -euo pipefail
action=$1
dir=$(cd "$(dirname "$2")" && pwd)/$(basename "$2")
port=${3:-$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')}
cd /  # the server user may not be allowed into the caller's folder
bin=$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -n 1)
run_as_postgres() { if [ "$(id -u)" = 0 ]; then su postgres -s /bin/bash -c "$*"; else bash -c "$*"; fi; }
case "$action" in
  start)
    mkdir -p "$dir"
    if [ "$(id -u)" = 0 ]; then
      chown postgres "$dir"
      chmod go+x "$(dirname "$dir")"  # the server user must reach its folder (mktemp makes 0700 folders)
    fi
    run_as_postgres "'$bin/initdb' -D '$dir/data' -A trust -U postgres" >/dev/null
    run_as_postgres "'$bin/pg_ctl' -D '$dir/data' -l '$dir/server.log' -w -o \"-h 127.0.0.1 -p $port -k '$dir'\" start" >/dev/null
    "$bin/psql" -h 127.0.0.1 -p "$port" -U postgres -q -c "CREATE DATABASE wildfire_test" >/dev/null
    echo "postgresql://postgres@127.0.0.1:$port/wildfire_test"
    ;;
  stop)
    run_as_postgres "'$bin/pg_ctl' -D '$dir/data' -m fast stop" >/dev/null || true
    ;;
  *)
    echo "usage: $0 start|stop DIR [PORT]" >&2
    exit 2
    ;;
esac
