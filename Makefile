# sdax: `make demo` and `make test` do all the set-up on a fresh machine.
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
STAMP := $(VENV)/.installed
export WARP_CACHE_PATH ?= $(HOME)/.cache/warp

.PHONY: install demo test lint bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	# the CPU build of torch that lies on this machine's disk first; pyproject keeps torch>=2.9 loose
	$(PIP) install -q torch==2.13.0 || $(PIP) install -q "torch>=2.9"
	$(PIP) install -q -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)

demo: install
	rm -rf runs/demo/leap
	$(VENV)/bin/sdax train leap --device cpu --num-envs 8 --iterations 3 --out runs/demo --name leap
	$(VENV)/bin/sdax evaluate-skills runs/demo/leap --device cpu --skills 8 --repeats 2 --episode-length 2

test: install
	$(VENV)/bin/pytest -q -p no:cacheprovider

lint: install
	$(VENV)/bin/ruff check sdax tests scripts

bench: install
	$(VENV)/bin/sdax bench leap --num-envs 1024,4096,16384

clean:
	rm -rf $(VENV) runs
