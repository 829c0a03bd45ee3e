# The two commands of the README: `make demo` and `make test`. Each builds .venv first.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

# Every ROS process started here stays on this machine, on its own domain, logging to /tmp.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= $(shell echo $$(( $$$$ % 90 + 10 )))
export ROS_LOG_DIR ?= $(shell mktemp -d /tmp/ride_vibration_roslog.XXXXXX)
export MPLBACKEND := Agg

.PHONY: venv demo test test-fast lint bench clean
venv: $(STAMP)

$(STAMP): requirements.txt setup.py setup.cfg package.xml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade 'pip>=23'
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps -e .
	touch $@

demo: venv
	$(PY) -m ride_vibration demo --out demo_output

# Three workers on two cores: the process tier in two lanes, each on a worker of its own
# (test/conftest.py ROS_LANES: a lane's tests one after another, mostly waiting on real-time
# streams, about half a core each), the in-process tests on the third worker and on each
# lane's worker once its lane is done (scopes go out in collection order). One lane on two
# workers left the lane the critical path (8:52, the other worker idle for its last 2 min);
# two lanes on three: 5:21, the workers within 7 s of each other. The 25 longest tests are
# listed at the end. The lint runs inside the suite (test_flake8, test_pep257), as under
# colcon test.
test: venv
	$(PY) -m pytest -q -n 3 --dist loadgroup --no-loadscope-reorder --durations=25

# The development tier: in-process tests only (no ROS processes, no colcon: the `ros` marker,
# set by test/conftest.py), none marked `slow` and no lint (`make lint`).
test-fast: venv
	$(PY) -m pytest -q -n 2 --dist loadgroup -m 'not ros and not slow and not linter' --durations=10

# The ament linters of the suite (ament_flake8, ament_pep257), as colcon test runs them.
lint: venv
	$(PY) -m pytest -q -n 2 -m linter

bench: venv
	$(PY) -m ride_vibration bench --json

clean:
	rm -rf $(VENV) build install log demo_output .pytest_cache
