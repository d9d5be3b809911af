# The two set-up commands of the README (`make demo`, `make test`) bootstrap .venv from nothing but
# python3 with venv, installing exactly the versions of requirements/lock.txt (hash-checked), then the
# package itself without dependencies. A stamp keyed on the hash of setup.cfg, pyproject.toml and the
# lock makes a re-run with an up-to-date .venv install nothing.
#
#   make lock         regenerate requirements/lock.txt from setup.cfg's [all,dev] extras (uv pip compile)
#   make test-latest  a second environment (.venv-latest) with the newest releases setup.cfg admits,
#                     then the suite: how an upgrade is tried before `make lock` makes it the default
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
LOCK := requirements/lock.txt
BASE_LOCK := requirements/base.txt
PINS := requirements/pins.in
UV_PIN := uv==0.13.15
# Where this machine kind keeps its local wheels (the CPU build of torch); skipped when absent.
FIND_LINKS ?= /opt/wheels
FIND_LINKS_ARG = $(if $(wildcard $(FIND_LINKS)),--find-links $(FIND_LINKS))
HASH = $(shell $(PYTHON) -c "import hashlib;print(hashlib.sha256(b''.join(open(f,'rb').read() for f in ('setup.cfg','pyproject.toml','$(LOCK)'))).hexdigest()[:16])")
STAMP = $(VENV)/.installed-$(HASH)

.PHONY: demo test lint clean venv lock test-latest wheel-check

venv: $(STAMP)

$(STAMP): setup.cfg pyproject.toml $(LOCK)
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --require-hashes --no-deps -r $(LOCK)
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	$(BIN)/python -m pip check
	@rm -f $(VENV)/.installed-*
	@touch $@

demo: venv
	$(BIN)/sdm demo

# The test environment has every extra but gurobi, so a missing package or backend fails instead of skipping.
test: venv
	@SDM_REQUIRE_ALL_BACKENDS=$${SDM_REQUIRE_ALL_BACKENDS:-1} $(BIN)/python -m pytest -q $(PYTEST_ARGS); rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests (exit 5); treated as a failure" >&2; exit 1; fi; \
	exit $$rc

lint: venv
	$(BIN)/ruff check sdm_core tests benchmarks

.venv-tools/bin/uv:
	$(PYTHON) -m venv .venv-tools
	.venv-tools/bin/python -m pip install --quiet $(UV_PIN)

lock: .venv-tools/bin/uv
	.venv-tools/bin/uv pip compile setup.cfg --extra all --extra dev --generate-hashes --quiet \
	    --python-version 3.11 --python-platform x86_64-manylinux_2_28 --constraint $(PINS) \
	    $(FIND_LINKS_ARG) --custom-compile-command "make lock" -o $(LOCK)
	.venv-tools/bin/uv pip compile setup.cfg --generate-hashes --quiet \
	    --python-version 3.11 --python-platform x86_64-manylinux_2_28 --constraint $(LOCK) \
	    --custom-compile-command "make lock" -o requirements/base.txt

test-latest:
	rm -rf .venv-latest
	$(PYTHON) -m venv .venv-latest
	.venv-latest/bin/python -m pip install --quiet --upgrade pip
	.venv-latest/bin/python -m pip install --quiet --upgrade --upgrade-strategy eager -c $(PINS) -e ".[all,dev]"
	.venv-latest/bin/python -m pip freeze --exclude-editable > .venv-latest/freeze.txt
	@echo "versions tried: .venv-latest/freeze.txt"
	.venv-latest/bin/python -m pytest -q $(PYTEST_ARGS)

# The light install of a pipeline author: the built wheel without extras, in a fresh venv.
wheel-check: venv
	rm -rf dist .venv-wheel
	$(BIN)/python -m build --wheel --no-isolation --outdir dist . >/dev/null 2>&1 || \
	    $(BIN)/python -m build --wheel --no-isolation --outdir dist .
	$(PYTHON) -m venv .venv-wheel
	.venv-wheel/bin/python -m pip install --quiet --require-hashes --no-deps \
	    -r $(BASE_LOCK)
	.venv-wheel/bin/python -m pip install --quiet --no-deps dist/sdm_core-*.whl
	.venv-wheel/bin/python -m pip check
	cd /tmp && $(CURDIR)/.venv-wheel/bin/python $(CURDIR)/.ci/wheel_check.py

clean:
	rm -rf $(VENV) .venv-latest .venv-wheel .venv-tools demo_out dist build
