# The two commands of the README: `make demo` (the main job) and `make test`.
# Each creates .venv and installs what it needs; nothing has to be installed by hand.
# The interpreter of .venv: Debian's python3.11 where the machine has it with venv support,
# else python3. Debian's is a statically linked build; the substep runs about 7% fewer
# instructions on it than on pyenv's shared-library 3.11 (callgrind, same code, bit-identical
# results).
PY ?= $(shell /usr/bin/python3.11 -c 'import ensurepip, venv' >/dev/null 2>&1 \
	&& echo /usr/bin/python3.11 || echo python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench tables clean

# the stride kernel is compiled by pip install -e . (setup.py); a change to it reinstalls
$(STAMP): pyproject.toml setup.py rhex_gym/physics/_stride.c rhex_gym/physics/_stride_build.py
	test -x $(BIN)/pip || { rm -rf $(VENV) && $(PY) -m venv $(VENV); }
	$(BIN)/python -m pip install --quiet --upgrade pip
	# torch first: 2.13.0 is the CPU wheel on this disk; a newer one would be a CUDA download.
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e ".[train,render,plot,dev,cluster]"
	touch $(STAMP)

# writes into out/ (ignored by git); results/table1_static.* are the reference copies
demo: $(STAMP)
	$(BIN)/python experiments/benchmark_classifier.py --track table1 --mode static \
		--json out/table1_static.json --plot out/table1_static.png

test: $(STAMP)
	$(BIN)/python -m ruff check .
	SDL_VIDEODRIVER=dummy $(BIN)/python -m pytest -q -m "not slow" --doctest-modules rhex_gym wrappers tests

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e ".[bench]"
	$(BIN)/python experiments/benchmark_env.py

# The marker tables shipped in wrappers/tables/ (rebuild after any change to the physics).
tables: $(STAMP)
	$(BIN)/python experiments/build_marker_table.py --stiffness 30000 15000 10000 8000 5000 \
		--out wrappers/tables/table1.npz --plot results/marker_table_table1.png
	$(BIN)/python experiments/build_marker_table.py --stiffness 30000 15000 10000 8000 5000 \
		--grounds sand mud ice --out wrappers/tables/grounds.npz

clean:
	rm -rf $(VENV) .pytest_cache
