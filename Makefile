# Two entry points, each self-contained on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test setup system-deps clean

# Offscreen rendering needs Mesa's EGL (or OSMesa); install it only when it is missing.
system-deps:
	@if ! ldconfig -p | grep -q 'libEGL_mesa\|libOSMesa'; then \
	  echo "installing Mesa EGL/OSMesa for offscreen rendering"; \
	  apt-get update -qq && apt-get install -y -qq libegl1 libegl-mesa0 libosmesa6 >/dev/null; \
	fi

$(STAMP): pyproject.toml constraints.txt
	$(MAKE) system-deps
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -c constraints.txt -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/pregrasp demo

test: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/python -m pytest

clean:
	rm -rf $(VENV) build *.egg-info
