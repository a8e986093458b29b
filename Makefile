# PrefLab's entry points. Every target that runs code first brings the
# environment up to date itself (virtual environment, Python packages, the
# Debian packages for headless rendering, browser tests and the reverse-proxy
# test, the front end's node modules and build), so a fresh Debian machine
# needs nothing but Python 3.11, Node 20, npm and apt.

PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
APT_PACKAGES := chromium libegl1 libegl-mesa0 libgl1-mesa-dri ffmpeg espeak-ng nginx-light
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: help serve simulate test test-fast lint typecheck pytest frontend-test frontend-format api-types api-types-check setup python-env extras system-packages frontend robot-domains dist clean

help:
	@echo "make serve          start the study server (SQLite, demo study) and print its links; PORT=, HOST="
	@echo "make test           lint, type-check and run the whole test suite (what CI runs)"
	@echo "make test-fast      lint and the tests not marked slow or e2e (the inner loop)"
	@echo "make simulate       run the paper's RQ1 simulation at a small size"
	@echo "make dist           build the wheel, front end and migrations inside (dist/)"
	@echo "make setup          the virtual environment, Debian packages and the built front end"
	@echo "make extras         the optional packages the tests and benchmarks need (torch CPU, ...)"
	@echo "make robot-domains  build the JACO and Blossom domain files (var/domains)"
	@echo "make lint           ruff check and ruff format --check"
	@echo "make typecheck      mypy --strict over backend/preflab"
	@echo "make pytest         the Python tests only (PYTEST_WORKERS=2)"
	@echo "make frontend-test  the front end's vitest suite"
	@echo "make frontend-format  prettier's check of the front end"
	@echo "make api-types      regenerate the front end's API types from the server's schema"
	@echo "make api-types-check  fail if they are stale"
	@echo "make frontend       npm ci and build the front end"
	@echo "make system-packages  the Debian packages for rendering, browsers and the proxy test"
	@echo "make python-env     the virtual environment (.venv) with the locked packages"
	@echo "make clean          remove .venv, node modules, builds and var/"

# --- set-up ---------------------------------------------------------------

# Every install goes through requirements/constraints.txt (scripts/lock writes it),
# so the versions are the ones the suite last passed with, not the newest of the day.
# An edited dependency list or constraints file reinstalls; an unchanged one costs nothing.
CONSTRAINTS := requirements/constraints.txt
PIP_INSTALL := $(BIN)/python -m pip install --quiet -c $(CONSTRAINTS)
# pip itself is pinned here: it resolves everything else.
PIP_VERSION := 26.3.1

$(VENV)/.stamp: pyproject.toml $(CONSTRAINTS)
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found; PrefLab needs Python 3.11 (set PYTHON=...)"; exit 1; }
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet 'pip==$(PIP_VERSION)'
	$(PIP_INSTALL) -e '.[dev]'
	@touch $@

python-env: $(VENV)/.stamp

# The optional extras the tests and benchmarks need but the server does not:
# the RQ2 domain builders (torch, Box2D, pyribs, resemblyzer, pylips), Dask's
# distributed (simulation sweeps on a cluster) and BoTorch (the peer
# comparison). torch is the pinned CPU build, installed on its own first so
# that nothing that depends on it pulls another build.
$(VENV)/.stamp-extras: $(VENV)/.stamp
	$(PIP_INSTALL) torch
	$(PIP_INSTALL) -e '.[dev,rq2,cluster,peers]'
	@touch $@

extras: $(VENV)/.stamp-extras

# apt-get runs only when a package is missing, so repeated runs stay offline. It waits
# for the package database's lock (another install may be running) instead of failing.
APT_GET := apt-get -o DPkg::Lock::Timeout=600
system-packages:
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=""; [ "$$(id -u)" = 0 ] || SUDO=sudo; \
	  log=$$(mktemp); \
	  { $$SUDO $(APT_GET) update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO $(APT_GET) install -y -qq --no-install-recommends $$missing; } >$$log 2>&1 \
	    || { cat $$log; echo "error: apt-get could not install:$$missing"; exit 1; }; \
	fi

frontend/node_modules/.stamp: frontend/package-lock.json
	cd frontend && npm ci --no-audit --no-fund
	@touch $@

frontend/dist/index.html: frontend/node_modules/.stamp $(shell find frontend/src frontend/api-docs frontend/index.html frontend/vite.config.ts frontend/tsconfig.json -type f 2>/dev/null)
	cd frontend && npm run build

frontend:
	@if [ -f frontend/package.json ]; then $(MAKE) --no-print-directory frontend/dist/index.html; fi

setup: python-env system-packages frontend

# The robot domains (JACO handover, Blossom gesture) are built, not shipped:
# deterministic from the seed, about a minute on two cores.
ROBOT_DOMAINS := var/domains/jaco-handover.npz var/domains/blossom-gesture.npz
$(ROBOT_DOMAINS) &: | python-env system-packages
	$(BIN)/preflab robots build --domain all --seed 0 --out var/domains

robot-domains: $(ROBOT_DOMAINS)

# --- the two quick-start commands ---------------------------------------

# `make serve PORT=8081` (or HOST=0.0.0.0) picks where the server listens.
HOST ?= 127.0.0.1
PORT ?= 8000
serve: setup robot-domains
	$(BIN)/preflab serve --dev --demo --host $(HOST) --port $(PORT)

test: setup extras
	$(MAKE) --no-print-directory lint typecheck api-types-check frontend-format frontend-test pytest

# --- parts of the test command ------------------------------------------

lint:
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

typecheck:
	$(BIN)/mypy

frontend-test:
	@if [ -f frontend/package.json ]; then cd frontend && npm test; fi

frontend-format:
	cd frontend && npm run --silent format:check

# frontend/src/generated/openapi.ts holds the TypeScript types of both APIs,
# generated from the server's OpenAPI document; the check fails, showing the
# difference, when a schema changed and the file was not regenerated.
api-types-check:
	cd frontend && PREFLAB=$(abspath $(BIN))/preflab node scripts/api-types.mjs --check

api-types: python-env frontend/node_modules/.stamp
	cd frontend && PREFLAB=$(abspath $(BIN))/preflab node scripts/api-types.mjs

# With the machine's PostgreSQL server, or a throwaway one when none answers. Two
# worker processes (pytest-xdist): much of the suite waits on servers, browsers and
# PostgreSQL, and the other worker's tests fill that time; --dist loadfile keeps a
# module's tests, and so its module fixtures, on one worker.
PYTEST_WORKERS ?= 2
PYTEST := scripts/with-test-postgres $(BIN)/pytest -n $(PYTEST_WORKERS) --dist loadfile
pytest:
	$(PYTEST)

# The inner loop: lint and the tests not marked slow or e2e (docs/benchmarks.md, "The
# test suite"); `make test` is the whole suite, as CI runs it.
test-fast: python-env
	$(BIN)/ruff check .
	$(PYTEST) -q -m "not slow and not e2e"

simulate: python-env
	$(BIN)/preflab simulate --dims 4 8 --users 10 --iterations 30 --k 4 --jobs 2 --out var/simulate

# --- the wheel -----------------------------------------------------------

# dist/preflab-<version>-py3-none-any.whl: the package with its migrations, shipped
# protocols and built front end inside (setup.py copies them in as preflab/_data), so it
# serves from any folder; its data go under PREFLAB_HOME (preflab/resources.py). Built
# with the environment's locked setuptools (no build isolation: nothing is downloaded),
# from a fresh build tree, with file times from the last commit (SOURCE_DATE_EPOCH).
VERSION = $(shell sed -n 's/^version = "\(.*\)"/\1/p' pyproject.toml)
WHEEL := dist/preflab-$(VERSION)-py3-none-any.whl
dist: python-env frontend
	@test -f frontend/dist/index.html || { echo "error: frontend/dist/index.html is missing (make frontend)"; exit 1; }
	rm -rf build $(WHEEL)
	SOURCE_DATE_EPOCH=$$(git log -1 --format=%ct 2>/dev/null || date +%s) \
	  $(BIN)/python -m pip wheel --quiet --no-deps --no-build-isolation -w dist .
	rm -rf build
	@test -f $(WHEEL) || { echo "error: pip wheel did not write $(WHEEL) (not a pure wheel?)"; ls dist; exit 1; }
	@echo "$(WHEEL): $$(du -h $(WHEEL) | cut -f1)"

clean:
	rm -rf $(VENV) frontend/node_modules frontend/dist var build dist
