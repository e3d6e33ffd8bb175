# Quick start: `make demo` runs the main job on the embedded default, `make test` runs the tests.
# Both create .venv and install the project when it is missing or pyproject.toml changed.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
JS := tests/js
JS_STAMP := $(JS)/node_modules/.installed-stamp

.PHONY: test demo lint bench clean system-deps

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,dev]'
	touch $@

# The independent MCAP check uses the TypeScript reader @mcap/core; skipped where npm is absent.
$(JS_STAMP): $(JS)/package.json $(JS)/package-lock.json
	if command -v npm >/dev/null 2>&1; then cd $(JS) && npm ci --silent --no-audit --no-fund && touch node_modules/.installed-stamp; fi

# Debian packages the tests drive for real: headless Chromium for the phone page, espeak-ng
# to speak a WAV for the server-side recogniser, libfreenect with its replay library fakenect
# (and headers, to build libfreenect's Python binding 'freenect' into the venv) for the Kinect
# driver. Installed when missing and apt-get can (as root); where neither, those tests skip
# and say why.
SYSTEM_PACKAGES := chromium espeak-ng libfreenect-bin libfreenect-dev
FREENECT_STAMP := $(VENV)/.freenect-stamp
system-deps:
	@missing=""; for p in $(SYSTEM_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || command -v $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ] && command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	fi

# libfreenect's binding is not on Debian 12 as a package: built from PyPI against its headers.
$(FREENECT_STAMP): $(STAMP) | system-deps
	if [ -f /usr/include/libfreenect.h ] || [ -f /usr/include/libfreenect/libfreenect.h ]; then \
		$(BIN)/python -m pip install --quiet 'freenect>=0.1' && touch $@ || \
		echo "freenect binding did not build: the Kinect v1 (fakenect) test skips and says why"; fi

test: $(STAMP) $(JS_STAMP) system-deps $(FREENECT_STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest

demo: $(STAMP)
	$(BIN)/netrobot demo

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	for b in bench/*.py; do $(BIN)/python $$b; done

clean:
	rm -rf $(VENV) $(JS)/node_modules .pytest_cache
