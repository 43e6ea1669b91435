# linkadapt — the documented entry points. `make demo` and `make test` work on a fresh clone.
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
STAMP := $(VENV)/.installed

.PHONY: install demo test test-slow bench bench-quick lint clean

install: $(STAMP)

# torch==2.13.0 first so pip takes the CPU build on disk instead of a multi-GB CUDA build.
$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q torch==2.13.0
	$(PIP) install -q -e '.[test]'
	touch $(STAMP)

demo: install
	$(VENV)/bin/linkadapt demo

lint: install
	$(VENV)/bin/ruff check .

# Two worker processes (pytest-xdist); --dist loadscope keeps a module on one worker, so its
# module-scoped fixtures (real studies) are built once, not once per worker.
test: install
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q -n 2 --dist loadscope

test-slow: install
	$(PY) -m pytest -q -m slow -n 2 --dist loadscope

bench: install
	$(PY) -m bench

bench-quick: install
	$(PY) -m bench --quick

clean:
	rm -rf results/report results/bench.json .pytest_cache
