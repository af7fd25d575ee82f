# tangleidx: `make demo` builds the sample index and queries it; `make test` runs the tests.
# Both create ./.venv and install the project into it on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
INDEX := out/sample.h5

.PHONY: install demo test samples eval bench bench-quick clean clean-cache warmup

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[test]"
	touch $(STAMP)

install: $(STAMP) warmup

# Compile numba's kernels ahead (about 20 s, once) unless they are cached already, so that the
# demo's first command does not wait for them. (`make test` clears the cache first, so it does
# not warm up.)
warmup: $(STAMP)
	$(BIN)/python -m tangleidx.warmup --if-cold

demo: $(STAMP) warmup
	$(BIN)/tangleidx build sample_bvh -o $(INDEX)
	$(BIN)/tangleidx info $(INDEX)
	$(BIN)/tangleidx query $(INDEX) headlock:60 -k 5 --exclude-clip
	$(BIN)/tangleidx query $(INDEX) headlock_swapped:50 -k 3 --exclude-clip
	$(BIN)/tangleidx query $(INDEX) headlock_swapped:50 -k 3 --exclude-clip --swap

test: $(STAMP) clean-cache
	$(BIN)/python -m pytest -q

# numba's on-disk cache does not see edits to kernels called from another module.
clean-cache:
	find tangleidx -name '*.nbi' -delete -o -name '*.nbc' -delete

samples: $(STAMP)
	$(BIN)/python -m tangleidx.samples sample_bvh

# The labelled evaluation set (docs/RETRIEVAL.md): generate, index, score each method.
EVAL_DIR := out/eval_bvh
EVAL_INDEX := out/eval.h5
eval: $(STAMP)
	$(BIN)/python -m tangleidx.evalset $(EVAL_DIR)
	rm -f $(EVAL_INDEX)
	$(BIN)/tangleidx build $(EVAL_DIR) -o $(EVAL_INDEX) -q
	$(BIN)/tangleidx evaluate $(EVAL_INDEX) $(EVAL_DIR)/labels.csv -k 10 --every 2 -q \
		--method topology --method paper --method joints

bench-quick: $(STAMP)
	$(BIN)/python benchmarks/run.py --quick

bench: $(STAMP)
	$(BIN)/python -m pip install -q -e ".[test,bench]"
	$(BIN)/python benchmarks/run.py

clean:
	rm -rf $(VENV) out .pytest_cache .hypothesis
