# Reference tool for monocular 3D vehicle localisation from roadside cameras.
#   make setup   .venv with every dependency (idempotent, quick when nothing changed)
#   make test    setup + the test suite
#   make demo    setup + the main job, float32 on any CPU (DEMO_ARGS="--cpu-bf16 auto": bfloat16 where native; --help for more)
#   make demo-real  setup + synthetic-to-real on scene A's real camera (needs ../shared/reference)
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip --disable-pip-version-check -q
STAMP := $(VENV)/.installed
APT_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libgl1 libopengl0 libosmesa6 chromium gcc libc6-dev
export PYOPENGL_PLATFORM ?= egl

.PHONY: setup system-deps test demo demo-real bench-simgen bench-model bench-train bench-calib-sweep bench-calib bench-infer clean

setup: system-deps $(STAMP)

system-deps:
	@missing=""; for p in $(APT_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=""; [ "$$(id -u)" -ne 0 ] && SUDO="sudo"; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends $$missing >/dev/null; \
	fi

$(STAMP): pyproject.toml Makefile
	@test -x $(PY) || python3 -m venv $(VENV)
	$(PIP) install "torch==2.13.0"
	$(PIP) install "pyrender==0.1.45"
	# second step on purpose: pyrender pins PyOpenGL 3.1.0, which cannot use OSMesa
	$(PIP) install "PyOpenGL==3.1.9"
	$(PIP) install -e ".[torch,test]"
	@touch $(STAMP)

test: setup
	$(PY) -m pytest

demo: setup
	$(PY) scripts/demo.py $(DEMO_ARGS)

demo-real: setup
	$(PY) scripts/demo_real.py $(DEMO_ARGS)

bench-simgen: setup
	$(PY) scripts/bench_simgen.py

bench-model: setup
	$(PY) scripts/bench_model.py

bench-infer: setup
	$(PY) scripts/bench_infer.py

bench-train: setup
	$(PY) scripts/bench_train.py

bench-calib-sweep: setup
	$(PY) scripts/calib_perturbation_sweep.py

bench-calib: setup
	$(PY) scripts/bench_calib.py

clean:
	rm -rf $(VENV) runs/demo runs/demo-real .pytest_cache
