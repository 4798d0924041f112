# `make demo` and `make test` do all their own set-up (README, Quickstart): a .venv in the repo
# with the package installed editable, and, when run as root on a machine without Vulkan, Mesa's software
# Vulkan driver (GGUI renders through Vulkan; without it `run` falls back to a software renderer).

# The first Python in 3.10–3.12 (Taichi 1.7.4 has no wheels for newer ones).
PY ?= $(shell for p in python3.12 python3.11 python3.10 python3; do \
	command -v $$p >/dev/null 2>&1 && $$p -c 'import sys; sys.exit(not (3, 10) <= sys.version_info[:2] <= (3, 12))' 2>/dev/null \
	&& echo $$p && break; done)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench setup vulkan clean

demo: setup
	$(BIN)/taichi-sph

test: setup
	$(BIN)/python -m pytest

bench: setup
	$(BIN)/python benchmarks/run.py

setup: $(STAMP) vulkan

$(STAMP): pyproject.toml
	@test -n "$(PY)" || { echo "error: no Python 3.10-3.12 found (Taichi 1.7.4 needs one)" >&2; exit 1; }
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	@touch $(STAMP)

vulkan:
	@if ! ls /usr/share/vulkan/icd.d/*.json /etc/vulkan/icd.d/*.json 2>/dev/null | grep -q . \
	   || ! ldconfig -p 2>/dev/null | grep -q 'libvulkan.so.1'; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing Mesa's Vulkan driver (GGUI needs Vulkan)"; \
	    DEBIAN_FRONTEND=noninteractive apt-get update -q && \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -q mesa-vulkan-drivers libvulkan1; \
	  else \
	    echo "note: no Vulkan driver found; rendering will use the software renderer" >&2; \
	  fi; \
	fi

clean:
	rm -rf $(VENV) output media/demo .pytest_cache
