# navtool — developer entry points. Every target installs what it needs.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.navtool-installed

.PHONY: demo test test-all bench lint tables paper test-firmware install-firmware-tools clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/navtool plan missions/two_disks.toml -o demo-out/plan.json --plot demo-out/plan.png
	$(BIN)/navtool certify demo-out/plan.json --paths 512 --seed 1 --require 0.7 \
		--confidence 0.95 -o demo-out/certificate.json --plot demo-out/certificate.png \
		|| [ $$? -ge 3 ]  # 3 FAIL, 4 undecided: a verdict, printed, not a broken demo

test: $(STAMP)
	$(BIN)/python -m pytest -m "not heavy"

test-all: $(STAMP)
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check navtool tests benchmarks scripts

tables: $(STAMP)
	$(BIN)/navtool tables build

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py

# ARM cross-compiler and emulator for the firmware tests (Debian packages).
install-firmware-tools:
	command -v arm-none-eabi-gcc >/dev/null && command -v qemu-system-arm >/dev/null || \
	  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	    gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm; }

test-firmware: $(STAMP) install-firmware-tools
	$(BIN)/python -m pytest tests/test_firmware.py

paper: $(STAMP)
	$(BIN)/python scripts/reproduce_paper.py

clean:
	rm -rf $(VENV) demo-out .pytest_cache
