# The two commands of README.md: `make run` (default config, end to end) and `make test`.
# Both do their own set-up (scripts/setup.sh): libLLVM 19 if missing, .venv with pinned packages.
SHELL := /bin/bash
VENV := .venv/bin
CORES ?= 2

.PHONY: setup run smoke test unit lint report clean

setup:
	@bash scripts/setup.sh

run: setup
	@bash scripts/unlock_stale.sh
	PATH=$(PWD)/$(VENV):$$PATH $(VENV)/snakemake --profile workflow/profiles/default --cores $(CORES)
	PATH=$(PWD)/$(VENV):$$PATH $(VENV)/snakemake --profile workflow/profiles/default --cores $(CORES) --report results/report.html

smoke: setup
	@bash scripts/unlock_stale.sh --configfile config/smoke.yaml
	PATH=$(PWD)/$(VENV):$$PATH $(VENV)/snakemake --profile workflow/profiles/default --configfile config/smoke.yaml --cores $(CORES)

test: setup
	PATH=$(PWD)/$(VENV):$$PATH $(VENV)/python -m pytest tests

# The fast unit tests only (no workflow runs, no SLURM).
unit: setup
	PATH=$(PWD)/$(VENV):$$PATH $(VENV)/python -m pytest tests/unit

lint: setup
	$(VENV)/snakefmt --check Snakefile workflow
	PATH=$(PWD)/$(VENV):$$PATH $(VENV)/snakemake --lint --cores 1
	$(VENV)/ruff check src tests benchmarks

clean:
	rm -rf results .snakemake
