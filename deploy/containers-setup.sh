#!/usr/bin/env bash
# Idempotent set-up of Podman on a Debian 12 machine with no image registry
# (as root): the packages, a runtime configuration this kernel accepts, and
# a Debian 12 base image made with debootstrap from the machine's own apt
# mirror, imported as localhost/debian:bookworm. Prints one line and exits 1
# when Podman cannot run here; exits 0 when everything is ready.
set -euo pipefail
say() { echo "containers-setup: $*"; }
missing=()
for p in podman runc podman-compose debootstrap; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  [[ $(id -u) -eq 0 ]] || { say "need root to install ${missing[*]}"; exit 1; }
  say "installing ${missing[*]}"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
fi
conf=/etc/containers/containers.conf
if ! grep -q 'runtime = "runc"' "$conf" 2>/dev/null; then
  mkdir -p /etc/containers
  cat >"$conf" <<'CONF'
# sonomap deploy/containers-setup.sh: crun and unlimited rlimits are refused by this kernel.
[containers]
default_ulimits = ["nofile=4096:4096", "nproc=4096:4096"]
[engine]
runtime = "runc"
CONF
fi
if ! podman image exists localhost/debian:bookworm; then
  mirror=$(grep -rhoE 'https?://[^ ]*debian\.org/debian/?' /etc/apt/sources.list /etc/apt/sources.list.d/ 2>/dev/null | head -1 || true)
  mirror=${mirror:-http://deb.debian.org/debian}
  rootfs=$(mktemp -d /var/tmp/sonomap-rootfs.XXXXXX)
  say "making the base image with debootstrap from $mirror (a few minutes, once)"
  debootstrap --variant=minbase bookworm "$rootfs" "$mirror" >/dev/null
  tar -C "$rootfs" -c . | podman import --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'CMD ["/bin/bash"]' - localhost/debian:bookworm >/dev/null
  rm -rf "$rootfs"
fi
if ! podman run --rm localhost/debian:bookworm true 2>/tmp/sonomap-podman-check.log; then
  say "podman cannot run a container here: $(head -1 /tmp/sonomap-podman-check.log)"
  exit 1
fi
say "ready (podman $(podman --version | awk '{print $3}'), base image localhost/debian:bookworm)"
