# Two commands: `make demo` runs the whole pipeline on the embedded synthetic season,
# `make test` runs the test suite on two workers (pytest-xdist). Both set everything up first
# (.venv, Debian libraries).
.PHONY: setup demo test lock

setup:
	bash scripts/setup.sh

demo: setup
	PATH="$(CURDIR)/.venv/bin:$$PATH" .venv/bin/snakemake --cores 2 results/reid_metrics.csv

test:
	bash scripts/setup.sh --test
	PATH="$(CURDIR)/.venv/bin:$$PATH" .venv/bin/python -m pytest -q -n 2

# Regenerate environment.lock from a fresh venv holding the top-level requirements.
lock:
	bash scripts/lock.sh
