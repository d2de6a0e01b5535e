# Two commands do all the set-up: `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
CONFIG ?= config/excavator.yaml

.PHONY: run test test-fast bench soak vcan vcan-guest clean-logs install-service

UNIT_DIR ?= /etc/systemd/system

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

# The main job: simulator + controller as two processes on the default bus (udp_multicast).
run: $(STAMP)
	$(VENV)/bin/firmware-py demo --config $(CONFIG)

# host tests (after compiling the numba kernels into the cache, so no test's start-up pays for it),
# then the SocketCAN tests: on this kernel's vcan0 if it has CAN, else inside a
# virtme-ng qemu guest booting Debian's kernel (provisioned here, idempotently; rig/vcan_guest.py)
test: $(STAMP)
	$(PY) -m rig.provision host
	$(PY) -m sim_hil.warm
	$(PY) -m firmware_py.warm
	$(PY) -m pytest -ra tests --ignore=tests/vcan
	$(PY) -m rig.vcan_guest

# the SocketCAN tests alone (tests/vcan): guest or native, as above
vcan-guest: $(STAMP)
	$(PY) -m rig.vcan_guest

# measurements that print figures (never part of `make test`); writes logs/bench/<date>.json
bench: $(STAMP)
	$(PY) -m bench

# one hour of the HIL rig under the production real-time options: deadline misses, memory growth
soak: $(STAMP)
	$(PY) -m bench.soak

# unit tests only (seconds)
test-fast: $(STAMP)
	$(PY) -m pytest -q tests/unit

# Create and raise vcan0 on a Linux machine whose kernel has the vcan module (needs root).
vcan:
	modprobe vcan
	ip link show vcan0 >/dev/null 2>&1 || ip link add dev vcan0 type vcan
	ip link set up vcan0
	@echo "vcan0 is up; run both sides with CONFIG=config/rig-vcan.yaml make run"

# Install the controller as a systemd service (root); the unit is checked before it is installed.
install-service: $(STAMP)
	$(PY) -m rig.install_service

clean-logs:
	rm -f logs/*.mcap
