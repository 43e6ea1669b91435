# linkadapt — the documented entry points. `make demo` and `make test` work on a fresh clone.
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
STAMP := $(VENV)/.installed

.PHONY: install install-test demo test test-slow bench bench-quick lint docs clean

install: $(STAMP)

# torch first, so that pip never takes a multi-GB CUDA build by accident. TORCH picks the route:
#   auto  (default) PyTorch's CPU index, its documented CPU route, probed with a 5 s time-out
#         and no retries; where it cannot be reached, a plain install (a local wheel, or PyPI);
#   cpu   the CPU index only;   local  the plain install only;   cuda  PyPI's default build.
TORCH ?= auto
TORCH_VERSION := 2.13.0
CPU_INDEX := https://download.pytorch.org/whl/cpu
TORCH_STAMP := $(VENV)/.torch-$(TORCH)

$(TORCH_STAMP):
	test -x $(PY) || python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	case "$(TORCH)" in \
	  auto) $(PIP) install -q --timeout 5 --retries 0 --index-url $(CPU_INDEX) \
	          torch==$(TORCH_VERSION) 2>/dev/null || $(PIP) install -q torch==$(TORCH_VERSION) ;; \
	  cpu) $(PIP) install -q --index-url $(CPU_INDEX) torch==$(TORCH_VERSION) ;; \
	  local|cuda) $(PIP) install -q torch==$(TORCH_VERSION) ;; \
	  *) echo "TORCH must be auto, cpu, local or cuda, not '$(TORCH)'" >&2; exit 2 ;; \
	esac
	touch $@

# The runtime alone (make demo); make test adds the [test] extra.
$(STAMP): pyproject.toml $(TORCH_STAMP)
	$(PIP) install -q -e .
	touch $(STAMP)

TEST_STAMP := $(VENV)/.installed-test
$(TEST_STAMP): $(STAMP)
	$(PIP) install -q -e '.[test]'
	touch $(TEST_STAMP)

install-test: $(TEST_STAMP)

demo: install
	$(VENV)/bin/linkadapt demo

# docs/cli.md is generated from the parser and ScenarioConfig (a test checks it is current)
docs: install
	$(PY) -m linkadapt.study.cli._doc > docs/cli.md

lint: install-test
	$(VENV)/bin/ruff check .

# Two worker processes (pytest-xdist); --dist loadscope keeps a module on one worker, so its
# module-scoped fixtures (real studies) are built once, not once per worker.
test: install-test
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q -n 2 --dist loadscope

test-slow: install-test
	$(PY) -m pytest -q -m slow -n 2 --dist loadscope

bench: install-test
	$(PY) -m bench

bench-quick: install-test
	$(PY) -m bench --quick

clean:
	rm -rf results/report results/bench.json .pytest_cache
