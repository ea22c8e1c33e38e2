# Top-level Makefile of the SEM scan-generator project.
#
# This file is shared: each section belongs to the part of the project that owns its targets. Add a section
# for new targets (e.g. `test`) rather than editing another one; `make help` lists what each section provides.

.DEFAULT_GOAL := help
SHELL := /bin/sh

# ------------------------------------------------------------------------------------------------------------
# Hardware: lint, synthesis, bitstream for the Opal Kelly XEM3010 (rtl/board, tools/synth.sh, tools/ise_flow.sh)
# ------------------------------------------------------------------------------------------------------------

# FPGA part: xc3s1000-4fg320 (XEM3010-1000) or xc3s1500-4fg320 (XEM3010-1500).
PART      ?= xc3s1000-4fg320
# The main job `make run` runs (scangen subcommand and its options): the paper's square from an unknown start
# (image initialisation through the core). `make run MAIN_JOB="square --init truth"` is the run from the truth.
MAIN_JOB  ?= square --init image
VERILATOR ?= verilator
IVERILOG  ?= iverilog
VVP       ?= vvp
YOSYS     ?= yosys
# ISE install for `make bitstream` (either one; see tools/ise_flow.sh): ISE_DIR=/opt/Xilinx/14.7/ISE_DS or
# XILINX=/opt/Xilinx/14.7/ISE_DS/ISE. Empty: ngdbuild & co. must be on PATH.
ISE_DIR   ?=
XILINX    ?=
export YOSYS ISE_DIR XILINX

HW_BUILD   := build/hw
RTL_CORE   := $(sort $(wildcard rtl/*.v))
RTL_BOARD  := $(sort $(wildcard rtl/board/*.v))
LINT_VLT   := rtl/lint.vlt
BOARD_TB   := $(sort $(wildcard testbenches/verilog/board/*.v))
CORE_TB    := testbenches/verilog/tb_smoke.v

.PHONY: help lint synth bitstream sim-board sim-core clean-hw

help:
	@echo "Hardware targets (PART=$(PART); PART=xc3s1500-4fg320 for the XEM3010-1500):"
	@echo "  make lint       verilator --lint-only -Wall over rtl/*.v (top scan_core) and rtl/*.v + rtl/board/*.v"
	@echo "                  (top xem3010_top), waivers in $(LINT_VLT); plus an Icarus elaboration of the board top"
	@echo "  make synth      Yosys synth_xilinx -family xc3s -> $(HW_BUILD)/xem3010_top.edf, resource report and"
	@echo "                  logic-depth estimate in $(HW_BUILD)/resources.txt (fails if the design exceeds PART)"
	@echo "  make bitstream  synth, then ISE ngdbuild/map/par/trce/bitgen -> $(HW_BUILD)/xem3010_top.bit; without"
	@echo "                  ISE it stops after synthesis with a message (tools/ise_flow.sh exits 2)"
	@echo "  make sim-core   Icarus self-checking smoke test of scan_core (SPEC timing diagrams, transform)"
	@echo "  make sim-board  Icarus testbench of the board top: host packets in, result packets out"
	@echo "  make clean-hw   remove $(HW_BUILD)"

# Build directory; build/.gitignore keeps every build output out of git.
$(HW_BUILD):
	@mkdir -p $@ && { [ -f build/.gitignore ] || printf '*\n' > build/.gitignore; }

lint: | $(HW_BUILD)
	@command -v $(VERILATOR) >/dev/null 2>&1 || { \
	    echo "lint: error: Verilator not found (Debian/Ubuntu: apt-get install verilator; or set VERILATOR=)" >&2; \
	    exit 1; }
	$(VERILATOR) --lint-only -Wall --top-module scan_core $(LINT_VLT) $(RTL_CORE)
	$(VERILATOR) --lint-only -Wall --top-module xem3010_top $(LINT_VLT) $(RTL_CORE) $(RTL_BOARD)
	@if command -v $(IVERILOG) >/dev/null 2>&1; then \
	    echo "$(IVERILOG) -g2005 -s xem3010_top -o $(HW_BUILD)/elab.vvp rtl/*.v rtl/board/*.v" && \
	    $(IVERILOG) -g2005 -s xem3010_top -o $(HW_BUILD)/elab.vvp $(RTL_CORE) $(RTL_BOARD); \
	else \
	    echo "lint: note: iverilog not found, Icarus elaboration skipped (apt-get install iverilog)"; \
	fi
	@echo "lint: OK"

synth:
	tools/synth.sh $(PART)

bitstream: synth
	tools/ise_flow.sh $(PART)

sim-core: | $(HW_BUILD)
	@command -v $(IVERILOG) >/dev/null 2>&1 || { \
	    echo "sim-core: error: Icarus Verilog not found (Debian/Ubuntu: apt-get install iverilog)" >&2; exit 1; }
	$(IVERILOG) -g2005 -Wall -s tb_smoke -o $(HW_BUILD)/tb_smoke.vvp $(RTL_CORE) $(CORE_TB)
	$(VVP) -n $(HW_BUILD)/tb_smoke.vvp

sim-board: | $(HW_BUILD)
	@command -v $(IVERILOG) >/dev/null 2>&1 || { \
	    echo "sim-board: error: Icarus Verilog not found (Debian/Ubuntu: apt-get install iverilog)" >&2; exit 1; }
	$(IVERILOG) -g2005 -Wall -s tb_xem3010 -o $(HW_BUILD)/tb_xem3010.vvp $(RTL_CORE) $(RTL_BOARD) $(BOARD_TB)
	$(VVP) -n $(HW_BUILD)/tb_xem3010.vvp

clean-hw:
	rm -rf $(HW_BUILD)

# ------------------------------------------------------------------------------------------------------------
# Software: tools, tests, the main job, the benchmark (tools/deps.sh, tools/test.sh, crates/scangen-cli)
# ------------------------------------------------------------------------------------------------------------

.PHONY: deps test run bench mutants help-sw

help: help-sw
help-sw:
	@echo "Software targets:"
	@echo "  make deps       install Verilator/Icarus/Yosys from apt when root and missing (else say what to install)"
	@echo "  make run        the main job: scangen's default scenario through RTL + golden model in lockstep"
	@echo "  make test       everything CI runs: deps, lint, cargo test --release --workspace, mutation check,"
	@echo "                  synthesis report, bitstream flow stop without ISE"
	@echo "  make bench      lockstep cycles/s and the ratio to a plain C++ Verilator loop"
	@echo "  make mutants    the test-suite must fail on each deliberately broken RTL (tools/mutants.py)"

deps:
	sh tools/deps.sh

run: deps
	cargo run --release -p scangen -- $(MAIN_JOB)

test:
	sh tools/test.sh

bench: deps
	cargo run --release -p scangen -- bench

mutants: deps
	python3 tools/mutants.py
