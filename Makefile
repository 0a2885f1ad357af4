# fegran: two commands on a fresh Debian machine (as root, or with sudo):
#   make demo   -- set up what is missing, then run the main job (quick)
#   make test   -- set up what is missing, then run the default test suite
SHELL := /bin/bash
VENV  := .venv
PY    := $(VENV)/bin/python
SUDO  := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
APT_PKGS := python3-dolfinx-real python3-petsc4py-real python3-slepc4py-real \
            python3-mpi4py python3-meshio python3-scipy python3-matplotlib \
            python3-sympy python3-venv python3-pip openmpi-bin
# OpenMPI refuses root unless told so; tests and demos call mpirun.
export OMPI_ALLOW_RUN_AS_ROOT := 1
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM := 1
export OMPI_MCA_rmaps_base_oversubscribe := 1
export MPLBACKEND := Agg
# One thread per MPI rank: BLAS threads fight the ranks on a 2-core machine.
export OMP_NUM_THREADS := 1
export OPENBLAS_NUM_THREADS := 1

.PHONY: setup apt demo test test-slow test-mpi bench clean
setup: apt $(VENV)/.stamp

# Idempotent: installs only the Debian packages that are missing.
apt:
	@missing=$$(for p in $(APT_PKGS); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:" $$missing; \
	  $(SUDO) apt-get update -q && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -q $$missing; \
	fi

# The venv sees Debian's dolfinx; numpy is pinned to the system's numpy,
# otherwise pyvista pulls numpy 2 and petsc4py dies ("numpy.dtype size changed").
$(VENV)/.stamp: pyproject.toml
	@test -x $(PY) || /usr/bin/python3 -m venv --system-site-packages $(VENV)
	/usr/bin/python3 -c 'import numpy; print("numpy==" + numpy.__version__)' > $(VENV)/constraints.txt
	$(PY) -m pip install -q --disable-pip-version-check -c $(VENV)/constraints.txt -e '.[viz,test]'
	@touch $@

demo: setup
	$(VENV)/bin/fegran reproduce --quick --out results

test: setup
	$(PY) -m pytest -q $(PYTEST_ARGS)

test-slow: setup
	$(PY) -m pytest -q -m slow

bench: setup
	@for b in demos/benchmarks/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) results .pytest_cache
