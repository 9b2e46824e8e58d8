#!/usr/bin/env bash
# The image's HEALTHCHECK: GET /api/v1/health (no token needed) answers 200.
# Over TLS when the server has a certificate (the entry point's rule), else
# with bash's /dev/tcp: the image has no curl.
set -euo pipefail
port=${SONOMAP_HEALTH_PORT:-8080}
request=$'GET /api/v1/health HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n'
if [[ -f /etc/sonomap/tls/tls.crt || -n ${SONOMAP_TLS_CERT:-} ]]; then
  printf '%s' "$request" | timeout 3 openssl s_client -quiet -connect "127.0.0.1:$port" 2>/dev/null | head -1 | grep -q " 200 "
else
  exec 3<>"/dev/tcp/127.0.0.1/$port"
  printf '%s' "$request" >&3
  head -1 <&3 | grep -q " 200 "
fi
