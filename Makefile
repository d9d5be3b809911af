# The two set-up commands of the README. Both bootstrap .venv from nothing but python3 with venv:
# torch is installed first at the pinned CPU build, then the package with its dev extra. A stamp file
# keyed on the hash of setup.cfg makes a re-run with an up-to-date .venv skip the install entirely.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
TORCH_PIN := torch==2.13.0
STAMP = $(VENV)/.installed-$(shell $(PYTHON) -c "import hashlib,sys;print(hashlib.sha256(open('setup.cfg','rb').read()+open('pyproject.toml','rb').read()).hexdigest()[:16])")

.PHONY: demo test lint clean venv

venv: $(STAMP)

$(STAMP): setup.cfg pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet $(TORCH_PIN)
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	@rm -f $(VENV)/.installed-*
	@touch $@

demo: venv
	$(BIN)/sdm demo

test: venv
	@$(BIN)/python -m pytest -q $(PYTEST_ARGS); rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests (exit 5); treated as a failure" >&2; exit 1; fi; \
	exit $$rc

lint: venv
	$(BIN)/ruff check sdm_core tests benchmarks

clean:
	rm -rf $(VENV) demo_out
