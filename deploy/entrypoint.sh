#!/usr/bin/env bash
# The container's entry point. `sonomap-entrypoint` (no arguments, or
# options only) runs the server on 0.0.0.0:8080, its database and, when no
# auth file is mounted, a generated admin token on the volume:
#   /etc/sonomap/auth            a mounted token file (TOKEN ROLE [ROBOT] [sites=...] lines), used as it is
#   /var/lib/sonomap/auth        else the generated one, made on first start and printed once
#   /var/lib/sonomap/sonomap.db  the database
#   /etc/sonomap/tls/tls.crt     a mounted certificate chain and its key (tls.key): TLS only
#                                (https://, wss://); without them plain HTTP with --insecure,
#                                for a proxy or an ingress in front that terminates TLS
# `sonomap-entrypoint agent ...` runs sonomap-agent with the rest instead (a
# simulated robot of a compose fleet). SONOMAP_* variables set any other
# server setting (server/README.md has the table).
set -euo pipefail
if [[ ${1:-} == agent ]]; then
  shift
  exec /usr/local/bin/sonomap-agent "$@"
fi
data=/var/lib/sonomap
auth=/etc/sonomap/auth
if [[ ! -f $auth ]]; then
  auth=$data/auth
  if [[ ! -f $auth ]]; then
    token=$(od -An -tx1 -N24 /dev/urandom | tr -d ' \n')
    (umask 077 && printf '# generated on first start\n%s admin\n' "$token" >"$auth")
    echo "sonomap-entrypoint: no auth file mounted at /etc/sonomap/auth; generated an admin token, stored in $auth:"
    echo "sonomap-entrypoint: admin token: $token"
  fi
fi
tls=(--insecure)
if [[ -f /etc/sonomap/tls/tls.crt && -f /etc/sonomap/tls/tls.key ]]; then
  tls=(--tls-cert /etc/sonomap/tls/tls.crt --tls-key /etc/sonomap/tls/tls.key)
elif [[ -z ${SONOMAP_TLS_CERT:-} ]]; then
  echo "sonomap-entrypoint: no certificate at /etc/sonomap/tls/tls.crt and tls.key: plain HTTP (--insecure); tokens cross the network in the clear unless a proxy in front terminates TLS"
else
  tls=()  # SONOMAP_TLS_CERT and SONOMAP_TLS_KEY name them
fi
exec /usr/local/bin/sonomap-server --listen "${SONOMAP_LISTEN:-0.0.0.0:8080}" --db "${SONOMAP_DB:-$data/sonomap.db}" \
  --auth "${SONOMAP_AUTH:-$auth}" --web "${SONOMAP_WEB:-/usr/share/sonomap/web}" "${tls[@]}" "$@"
