#!/usr/bin/env bash
# A throwaway PostgreSQL server for the tests: the one implementation behind the unit tests'
# TestPostgres (tests/unit/server/test_postgres.h) and lib.sh's start_postgres.
#
#   tests/test_postgres.sh start DIR [WATCH_PID]   # prints the server's URL on stdout
#   tests/test_postgres.sh stop DIR                # stops it and removes DIR
#
# start: initdb into DIR/data (a copy of a cached initdb, see below), then a server that listens on no TCP address at all
# (listen_addresses = '') and only on a unix socket in DIR, trust authentication for its one
# user `safetune` (DIR is 0700: nobody else reaches the socket). As root (CI), initdb refuses to
# run, so the server runs as the unprivileged `postgres` user of Debian's package (else
# `nobody`), and DIR is handed to it. With WATCH_PID a watchdog stops the server and removes DIR
# when that process exits, however it exits (a crashed or killed test leaves no server behind).
# Without PostgreSQL it exits 77 and says what is missing (the callers skip).
# fsync is off: the tests kill safetune replicas, never the PostgreSQL server.
# SAFETUNE_PG_SERVER_OPTS adds server settings (e.g. "-c log_statement=all" to debug a test).
set -euo pipefail

self="$(cd "$(dirname "$0")" && pwd)/$(basename "$0")"
cmd="${1:?usage: $0 start|stop DIR [WATCH_PID]}"
dir="${2:?usage: $0 start|stop DIR [WATCH_PID]}"

pg_bin() {
  if [[ -n "${SAFETUNE_PG_BIN:-}" ]]; then
    echo "$SAFETUNE_PG_BIN"
    return
  fi
  local d
  for d in /usr/lib/postgresql/*/bin; do
    [[ -x "$d/initdb" && -x "$d/pg_ctl" ]] && echo "$d"
  done | sort -V | tail -n 1
}

as_owner() {  # runs "$@" as the server's owner
  if [[ $(id -u) -eq 0 ]]; then
    setpriv --reuid="$owner" --regid="$(id -g "$owner")" --clear-groups -- "$@"
  else
    "$@"
  fi
}

bin="$(pg_bin)"
owner="$(id -un)"
if [[ $(id -u) -eq 0 ]]; then
  owner=postgres
  getent passwd postgres >/dev/null || owner=nobody
fi

case "$cmd" in
  start)
    if [[ -z "$bin" ]]; then
      echo "PostgreSQL server binaries not found (/usr/lib/postgresql/*/bin/initdb; Debian package" \
           "postgresql-15, installed by docker/install-deps.sh; or set SAFETUNE_PG_BIN)" >&2
      exit 77
    fi
    mkdir -p "$dir"
    chmod 0700 "$dir"
    [[ $(id -u) -eq 0 ]] && chown "$owner" "$dir"
    # initdb is most of a start's cost (about 1.8 s of 2.4 s here), and every gtest case runs in
    # a process of its own under ctest: initdb runs once per user and PostgreSQL version into a
    # template beside the temporary directories (made under a lock, moved into place whole),
    # and each start copies it (0.1 s).
    version="$("$bin/initdb" --version | tr -c 'A-Za-z0-9.\n' '_')"
    template="${TMPDIR:-/tmp}/safetune-pg-template-$(id -u)-$version"
    if [[ ! -d "$template/data" ]]; then
      exec 9>"$template.lock"
      flock 9
      if [[ ! -d "$template/data" ]]; then
        rm -rf "$template.new"
        mkdir -m 0700 "$template.new"
        [[ $(id -u) -eq 0 ]] && chown "$owner" "$template.new"
        as_owner "$bin/initdb" -D "$template.new/data" -U safetune -A trust -E UTF8 --locale=C \
          --no-sync >"$dir/initdb.log" 2>&1 || { cat "$dir/initdb.log" >&2; exit 1; }
        mv "$template.new" "$template"
      fi
      exec 9>&-
    fi
    cp -a "$template/data" "$dir/data"
    as_owner "$bin/pg_ctl" -D "$dir/data" -l "$dir/server.log" -w -t 30 \
      -o "-c listen_addresses='' -k '$dir' -c fsync=off -c synchronous_commit=on -c full_page_writes=off -c max_connections=100 ${SAFETUNE_PG_SERVER_OPTS:-}" \
      start >/dev/null || { cat "$dir/server.log" >&2; exit 1; }
    if [[ -n "${3:-}" ]]; then
      watch_pid="$3"
      # The watchdog: its own session, no terminal, output nowhere (ctest waits for stdout).
      setsid bash -c '
        while kill -0 '"$watch_pid"' 2>/dev/null; do sleep 1; done
        bash "$0" stop "$1"' "$self" "$dir" </dev/null >/dev/null 2>&1 &
    fi
    echo "postgresql://safetune@/postgres?host=$dir"
    ;;
  stop)
    if [[ -n "$bin" && -f "$dir/data/postmaster.pid" ]]; then
      as_owner "$bin/pg_ctl" -D "$dir/data" -m immediate -w -t 30 stop >/dev/null 2>&1 || true
    fi
    rm -rf "$dir"
    ;;
  *)
    echo "usage: $0 start|stop DIR [WATCH_PID]" >&2
    exit 2
    ;;
esac
