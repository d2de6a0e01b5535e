#!/bin/sh
# Runs as root inside the virtme-ng guest (Debian's kernel, the host's filesystem read-only):
# bring up vcan0 and run tests/vcan.  $1 = the host directory shared read-write for results,
# $2 = the host's numba cache (drivers.jit.CACHE_DIR), copied to a writable place: numba refuses a
# cache directory it cannot write, and the checkout is read-only here.
set -e
out="$1"
# under the same name (the digest of the kernels' sources, drivers/jit.py), so it is used as it is
cache="$(mktemp -d /tmp/hil-numba-cache.XXXXXX)/$(basename "$2")"
mkdir -p "$cache"
[ -d "$2" ] && cp -a "$2/." "$cache/"
export NUMBA_CACHE_DIR="$cache"
modprobe vcan
modprobe can-raw
ip link add dev vcan0 type vcan 2>/dev/null || true
ip link set vcan0 mtu 72          # CANFD_MTU: carries 64-byte CAN FD frames as well
ip link set up vcan0
echo "guest: $(uname -r), $(nproc) CPUs, vcan0 up (mtu $(cat /sys/class/net/vcan0/mtu))"
export HIL_VCAN_CONFIG=config/rig-vcan-guest.yaml HIL_VCAN_OUT="$out" PYTHONDONTWRITEBYTECODE=1
# vcan-guest -k EXPR leaves the selection in the shared directory
if [ -s "$out/select" ]; then
    exec .venv/bin/python -m pytest -p no:cacheprovider -ra tests/vcan --junitxml="$out/junit.xml" -k "$(cat "$out/select")"
fi
exec .venv/bin/python -m pytest -p no:cacheprovider -ra tests/vcan --junitxml="$out/junit.xml"
