# SwarmPath: `make demo` flies the gate scenario in simulation; `make test` runs the whole suite.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# The Crazyflie firmware's SITL source (CrazySim's fork; swarmpath/sitl/build.py says where to get it): the one
# beside this repository when there is one, unless the environment names another
SWARMPATH_FIRMWARE_SRC ?= $(wildcard $(abspath ../shared/crazyflie-firmware-sitl))
export SWARMPATH_FIRMWARE_SRC

.PHONY: demo test quick lint setup clean browser docker-engine image image-ros2 safety scenes bench load firmware sitl firmware-tools

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,ros2]'
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/swarmpath run scenarios/gate.yaml

# The dashboard's browser test drives Debian's Chromium; as root (CI), install it when missing.
browser:
	@if [ ! -x /usr/bin/chromium ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing Debian's chromium for the browser test"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
	      || echo "note: could not install chromium; the browser test will be skipped"; \
	  else echo "note: no /usr/bin/chromium, the browser test will be skipped (apt-get install chromium)"; fi; \
	fi

# The compose test brings docker-compose.yml up in a Docker engine; as root (CI), install one when missing
# (Debian's docker.io, mmdebstrap for a base image without a registry, docker-compose)
docker-engine:
	@if ! command -v dockerd >/dev/null || ! command -v mmdebstrap >/dev/null || ! command -v docker-compose >/dev/null; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing Debian's docker.io, mmdebstrap and docker-compose for the compose test"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq docker.io mmdebstrap docker-compose >/dev/null) \
	      || echo "note: could not install a Docker engine; the compose test will be skipped"; \
	  else echo "note: no dockerd, mmdebstrap or docker-compose: the compose test will be skipped (apt-get install docker.io mmdebstrap docker-compose)"; fi; \
	fi

# The firmware tests build cf2 with the host's compiler; as root (CI), install the tools when missing
firmware-tools:
	@if [ -n "$(SWARMPATH_FIRMWARE_SRC)" ] && { ! command -v cmake >/dev/null || ! command -v gcc >/dev/null || ! command -v patch >/dev/null || ! command -v git >/dev/null; }; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing cmake, build-essential, patch and git for the firmware tests"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq cmake build-essential patch git >/dev/null) \
	      || echo "note: could not install them; the firmware tests will fail to build cf2"; \
	  else echo "note: cmake, gcc, patch or git missing: the firmware tests cannot build cf2 (apt-get install cmake build-essential patch git)"; fi; \
	fi

# The real Crazyflie firmware built for Linux (cf2), once per source and patch set, into ~/.cache/swarmpath/firmware
firmware: $(STAMP)
	$(BIN)/python -m swarmpath.sitl.build

# Flights against the real firmware: the pole three times, the paper's two cases with PID and Mellinger against
# the offline experiment (about 6 minutes) -> docs/results.md, "Against the real firmware"
sitl: firmware
	$(BIN)/python -m swarmpath.sitl.campaign --flights 3 --drones 2 --docs docs/results.md

# SwarmPath's image (the registry's python:3.11-slim as its base, else one made from Debian's packages)
image: $(STAMP)
	docker/build-image.sh swarmpath:latest

# The ROS 2 bridge's image (docker-compose.yml's ros2 service)
image-ros2: $(STAMP)
	docker/build-image.sh swarmpath-ros2:latest ros2

# Flights one at a time on one worker, the other tests beside them on a second, the timing tests last, alone
# (tests/conftest.py)
test: $(STAMP) browser docker-engine firmware-tools
	$(BIN)/ruff check .
	$(BIN)/lint-imports --no-cache
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup

# The inner loop: the unit tests, in pytest's own processes only (tests/conftest.py marks them)
quick: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 -m unit

# The safety campaigns in full (every fault, many hostile inputs; about 10 minutes) -> docs/safety.md
safety: $(STAMP) browser
	$(BIN)/python docs/make_safety.py

# The clutter campaign: 100 scenes of each kind, both drone models (about 2 minutes) -> docs/results.md
scenes: $(STAMP)
	$(BIN)/python docs/make_scenes.py

# The live stack at 4, 16, 50 and 200 drones, with and without the dashboard (about 5 minutes) -> docs/speed.md
bench: $(STAMP)
	$(BIN)/python benchmarks/bench_live.py --drones 4,16,50,200 --seconds 10 --both

# The gate beside a busy workstation: 10 flights with no load and with each of four loads (about 25 minutes)
# -> docs/speed.md, "Beside a busy workstation"
load: $(STAMP) browser
	$(BIN)/python benchmarks/bench_load.py --flights 10 --docs docs/speed.md

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/lint-imports --no-cache

clean:
	rm -rf $(VENV) runs .pytest_cache
