# The two commands of README.md: `make run` (default config, end to end) and `make test`.
# Both do their own set-up (scripts/setup.sh): libLLVM 19 if missing, .venv with pinned packages.
SHELL := /bin/bash
VENV := .venv/bin
CORES ?= 2
# The folder that gets results/ (and Snakemake's .snakemake/); default: here.
WORKDIR ?= .
SNAKEMAKE = PATH=$(CURDIR)/$(VENV):$$PATH $(VENV)/snakemake -s Snakefile --directory $(WORKDIR) \
	--profile workflow/profiles/default --cores $(CORES)

.PHONY: setup run smoke test unit lint report clean

setup:
	@bash scripts/setup.sh

# The config named by its full path: with another WORKDIR, Snakemake looks for the
# Snakefile's own default (config/config.yaml) inside that folder.
run: setup
	@WORKDIR=$(WORKDIR) bash scripts/unlock_stale.sh --configfile $(CURDIR)/config/config.yaml
	$(SNAKEMAKE) --configfile $(CURDIR)/config/config.yaml
	$(SNAKEMAKE) --configfile $(CURDIR)/config/config.yaml --report results/report.html

smoke: setup
	@WORKDIR=$(WORKDIR) bash scripts/unlock_stale.sh --configfile $(CURDIR)/config/smoke.yaml
	$(SNAKEMAKE) --configfile $(CURDIR)/config/smoke.yaml

test: setup
	PATH=$(CURDIR)/$(VENV):$$PATH $(VENV)/python -m pytest tests

# The fast unit tests only (no workflow runs, no SLURM).
unit: setup
	PATH=$(CURDIR)/$(VENV):$$PATH $(VENV)/python -m pytest tests/unit

lint: setup
	$(VENV)/snakefmt --check Snakefile workflow
	PATH=$(CURDIR)/$(VENV):$$PATH $(VENV)/snakemake --lint --cores 1
	$(VENV)/ruff check src tests benchmarks

clean:
	rm -rf results .snakemake
