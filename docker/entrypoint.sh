#!/bin/sh
# The image's entry point. `serve` (the default command) gets the container's defaults; any other
# command goes to safetune unchanged (`docker run IMAGE token create --name x`, `migrate`, ...).
#
# TLS when a certificate and its key are there:
#   SAFETUNE_TLS_CERT   PEM certificate (chain), default /run/secrets/safetune_tls_cert
#   SAFETUNE_TLS_KEY    PEM key (unencrypted),   default /run/secrets/safetune_tls_key
# Both readable: HTTPS on 0.0.0.0:8443. Neither there: plain HTTP on 127.0.0.1:8080 only, which a
# published port does not reach (plain HTTP is never exposed by default). Only one of them, or a
# variable naming a file that is not readable: an error, never a silent fallback to plain HTTP.
#   SAFETUNE_LISTEN     the listen address in either case (e.g. 0.0.0.0:8080 to expose plain
#                       HTTP on purpose, on a private network behind a TLS-terminating proxy)
#   SAFETUNE_DB         default /var/lib/safetune/safetune.db
# `healthcheck` probes /healthz on the same address and scheme (the Dockerfile's HEALTHCHECK).
# A new certificate is picked up on SIGHUP: `docker kill --signal HUP CONTAINER`.
set -eu

bin="${SAFETUNE_BIN:-/usr/local/bin/safetune}"
cert="${SAFETUNE_TLS_CERT:-/run/secrets/safetune_tls_cert}"
key="${SAFETUNE_TLS_KEY:-/run/secrets/safetune_tls_key}"
db="${SAFETUNE_DB:-/var/lib/safetune/safetune.db}"

tls=no
if [ -r "$cert" ] && [ -r "$key" ]; then
  tls=yes
elif [ -e "$cert" ] || [ -e "$key" ] || [ -n "${SAFETUNE_TLS_CERT:-}${SAFETUNE_TLS_KEY:-}" ]; then
  echo "safetune entrypoint: TLS needs both a readable certificate ($cert) and key ($key)" >&2
  exit 2
fi
if [ "$tls" = yes ]; then
  listen="${SAFETUNE_LISTEN:-0.0.0.0:8443}"
else
  listen="${SAFETUNE_LISTEN:-127.0.0.1:8080}"
fi

case "${1:-serve}" in
  serve)
    [ $# -gt 0 ] && shift
    if [ "$tls" = yes ]; then
      set -- serve --db "$db" --listen "$listen" --tls-cert "$cert" --tls-key "$key" "$@"
    else
      set -- serve --db "$db" --listen "$listen" "$@"
    fi
    ;;
  healthcheck)
    port="${listen##*:}"
    case "$listen" in
      \[*) host="[::1]" ;;
      *) host="127.0.0.1" ;;
    esac
    # -k: this probes the local process; the certificate's names need not include the loopback.
    if [ "$tls" = yes ]; then
      exec curl -fsS -k --max-time 3 "https://$host:$port/healthz"
    fi
    exec curl -fsS --max-time 3 "http://$host:$port/healthz"
    ;;
esac

if [ -n "${SAFETUNE_ENTRYPOINT_DRY_RUN:-}" ]; then
  printf '%s\n' "$bin" "$@"
  exit 0
fi
exec "$bin" "$@"
