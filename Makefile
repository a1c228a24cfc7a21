PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test bench clean

# headless GL for `exojax render` (Mesa software EGL); as root only, once (render tests skip without it)
EGL_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0

$(STAMP): pyproject.toml
	dpkg -s $(EGL_PACKAGES) >/dev/null 2>&1 || [ "$$(id -u)" != 0 ] || \
	  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $(EGL_PACKAGES); } || true
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/exojax run --out results/default

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/exojax bench

clean:
	rm -rf results .pytest_cache
