# fegran: two commands on a fresh Debian machine (as root, or with sudo):
#   make demo   -- set up what is missing, then run the main job (quick)
#   make test   -- set up what is missing, then run the default test suite
SHELL := /bin/bash
VENV  := .venv
PY    := $(VENV)/bin/python
SUDO  := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
# The Debian release decides where each piece comes from; the commands stay the same.
DEBIAN   := $(shell . /etc/os-release 2>/dev/null && echo $$VERSION_ID)
# libegl1 + libegl-mesa0: headless OpenGL (EGL, Mesa's software rasteriser) for
# the PyPI VTK that pyvista renders with; without them (and without an X
# server) VTK aborts at the first render.
APT_PKGS := python3-dolfinx-real python3-petsc4py-real python3-slepc4py-real \
            python3-mpi4py python3-meshio python3-scipy python3-matplotlib \
            python3-sympy python3-venv python3-pip openmpi-bin libegl1 libegl-mesa0 \
            python3-sphinx python3-myst-parser furo
ifeq ($(DEBIAN),12)
# Debian 12's numpy is 1.24: pip must never replace it (petsc4py is built against it;
# numpy 2 from PyPI ends in "numpy.dtype size changed").
PIN_NUMPY := 1
else
# Debian 13 and later: the real function space (scifem) and the test tools from Debian.
# Debian's pyvista/VTK 9.3 renders through X only, so pyvista and VTK come from
# PyPI (EGL off screen); Debian's numpy 2 needs no pin.
APT_PKGS += python3-scifem python3-tqdm python3-imageio python3-pytest \
            python3-pytest-timeout python3-hypothesis
PIN_NUMPY := 0
endif
# OpenMPI refuses root unless told so; tests and demos call mpirun.
export OMPI_ALLOW_RUN_AS_ROOT := 1
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM := 1
export OMPI_MCA_rmaps_base_oversubscribe := 1
# One machine: ranks talk over loopback (Open MPI 5 in a fresh Debian 13 root otherwise
# prints "Unable to find reachable pairing between local and remote interfaces").
export OMPI_MCA_btl_tcp_if_include := lo
export MPLBACKEND := Agg
# One thread per MPI rank: BLAS threads fight the ranks on a 2-core machine.
export OMP_NUM_THREADS := 1
export OPENBLAS_NUM_THREADS := 1

.PHONY: setup apt demo test test-slow test-mpi bench docs clean test-debian12 test-debian13
setup: apt $(VENV)/.stamp

# Idempotent: installs only the Debian packages that are missing.
apt:
	@missing=$$(for p in $(APT_PKGS); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:" $$missing; \
	  $(SUDO) apt-get update -q && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -q $$missing; \
	fi

# The venv sees Debian's dolfinx (system site packages); pip adds only what Debian lacks.
$(VENV)/.stamp: pyproject.toml Makefile
	@test -x $(PY) || /usr/bin/python3 -m venv --system-site-packages $(VENV)
	@if [ "$(PIN_NUMPY)" = 1 ]; then \
	  /usr/bin/python3 -c 'import numpy; print("numpy==" + numpy.__version__)'; \
	else : ; fi > $(VENV)/constraints.txt
	$(PY) -m pip install -q --disable-pip-version-check -c $(VENV)/constraints.txt -e '.[viz,test]'
	@touch $@

demo: setup
	$(VENV)/bin/fegran reproduce --quick --out results

test: setup
	$(PY) -m pytest -q $(PYTEST_ARGS)

test-slow: setup
	$(PY) -m pytest -q -m slow

# The same `make test` in a fresh root of the named Debian release (debootstrap; as root).
test-debian12 test-debian13:
	bash .ci/other-debian.sh $(subst test-debian,,$@) test

# The documentation: Sphinx from Debian (MyST for the Markdown pages, furo), every demo run with
# --tiny for its page's figures; -n -W: a stale cross-reference or any warning fails the build.
docs: setup
	$(PY) -m sphinx -n -W --keep-going -b html -q docs docs/_build/html
	@echo "docs: docs/_build/html/index.html"

bench: setup
	@for b in demos/benchmarks/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) results .pytest_cache docs/_build docs/demos
