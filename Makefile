# The front door. Every target bootstraps the virtual environment from nothing.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
SCENARIO ?= paper1-case1
RUN_DIR  := runs

.PHONY: demo test system-test mf4-test test-under-load test-repeat docker-check lint typecheck bench soak fleet-soak report sweep figures clean

$(STAMP): pyproject.toml railobs/pyproject.toml sim/pyproject.toml service/pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade "pip>=25.1"
	$(BIN)/python -m pip install --quiet -c constraints.txt --group dev \
		-e 'railobs[synth]' -e 'sim[udp-multicast,distributed]' -e 'service[udp-multicast,dashboard]'
	touch $(STAMP)

## demo: the rig emulator, the gateway and the live monitor on paper 1's scenario
##       (python-can virtual bus, Zenoh peer on loopback), then the estimation errors and figures;
##       `make demo DEMO_ARGS="-i socketcan -c vcan0"` runs it on a real bus
demo: $(STAMP)
	mkdir -p $(RUN_DIR)
	$(BIN)/python scripts/demo.py $(SCENARIO) --out $(RUN_DIR) $(DEMO_ARGS)

## test: lint, type-check, the unit tier, Debian's chromium (for the dashboard's browser test),
##       the integration and accuracy tiers, then the system tests on
##       real vcan (natively where the kernel has vcan, else in a cached qemu VM: tests/system/vm/);
##       each tier says how long it took. The unit and accuracy tiers run on TEST_JOBS
##       pytest-xdist workers (default: one per core), a file to a worker (a file's cached
##       runs and its Zenoh ports stay together); the integration tier runs one file at a
##       time: its gateways, rigs and adversaries keep real-time loops, and beside another
##       such file on a 2-core host they starved (the in-process gateway's wheel sigma
##       2-5 rad/s, never valid)
TEST_JOBS ?= auto
PARALLEL := -n $(TEST_JOBS) --dist loadfile
test: $(STAMP)
	@scripts/tier.sh lint $(MAKE) --no-print-directory lint
	@scripts/tier.sh typecheck $(MAKE) --no-print-directory typecheck
	@scripts/tier.sh unit $(BIN)/pytest $(PARALLEL) tests/unit
	@scripts/tier.sh browser scripts/browser.sh
	@scripts/tier.sh integration $(BIN)/pytest tests/integration
	@scripts/tier.sh accuracy $(BIN)/pytest $(PARALLEL) tests/accuracy
	@scripts/tier.sh system $(MAKE) --no-print-directory system-test
	@scripts/tier.sh mf4 $(MAKE) --no-print-directory mf4-test

## mf4-test: install the optional MDF4 support (asammdf, through python-can's mf4 extra) and
##           test it; last, because once installed python-can imports asammdf and pandas
##           with every `import can` (~0.5 s, ten times that in the emulated VM)
mf4-test: $(STAMP)
	$(BIN)/python -m pip install --quiet -c constraints.txt 'python-can[mf4]'
	$(BIN)/pytest tests/mf4

system-test: $(STAMP)
	tests/system/vm/run.sh $(BIN)/pytest -p no:cacheprovider tests/system

## test-under-load: `make test` beside HOGS busy loops at normal priority (default 2), which the
##                  target starts and stops itself: the suite must hold on a busy machine
HOGS ?= 2
test-under-load: $(STAMP)
	scripts/under-load.sh $(HOGS) $(MAKE) --no-print-directory test

## test-repeat: the system tier N times (default 10) in one VM boot beside HOGS busy loops
##              (default 2; HOGS=0 for an idle host), then each test's pass count
N ?= 10
test-repeat: $(STAMP)
	RAILOBS_VM_TIMEOUT_S=$$((1800 * $(N))) scripts/under-load.sh $(HOGS) \
		tests/system/vm/run.sh $(BIN)/python tests/system/repeat.py $(N)

lint: $(STAMP)
	$(BIN)/ruff check railobs sim service tests bench scripts
	$(BIN)/ruff format --check railobs sim service tests bench scripts

typecheck: $(STAMP)
	$(BIN)/mypy

## docker-check: build the gateway image with podman on a base made from Debian packages;
##               the build runs the gateway's self-check (needs root or podman + debootstrap)
docker-check: $(STAMP)
	bash scripts/docker-check.sh

## bench: speed figures as ratios against a baseline measured in the same run
bench: $(STAMP)
	$(BIN)/python bench/sim_speed.py
	$(BIN)/python bench/observer_step.py
	$(BIN)/python bench/rig_timing.py
	$(BIN)/python bench/tick_replay.py
	$(BIN)/python bench/gateway_loop.py
	$(BIN)/python bench/gateway_processes.py
	$(BIN)/python bench/gateway_ingest.py
	$(BIN)/python bench/dashboard.py

## soak: the default gateway, the rig and the terminal monitor as processes for SOAK_MINUTES
##       (default 10): overruns and CAN frames dropped as late over the whole run
SOAK_MINUTES ?= 10
soak: $(STAMP)
	$(BIN)/python bench/soak.py --minutes $(SOAK_MINUTES)

## fleet-soak: four gateways (each with its rig in a network namespace of its own), two linked
##             Zenoh routers and the monitor; each router killed and restarted, a gateway
##             partitioned, a gateway SIGKILLed and restarted, FLEET_CYCLES times (default 1);
##             one JSON line at the end (docs/fleet.md). Needs root or user namespaces
FLEET_OUTAGE_S ?= 10
FLEET_CYCLES ?= 1
fleet-soak: $(STAMP)
	$(BIN)/python bench/fleet_soak.py --outage-s $(FLEET_OUTAGE_S) --cycles $(FLEET_CYCLES)

## report: every observer on every shipped scenario, beside the papers' numbers (docs/results.md)
report: $(STAMP)
	$(BIN)/railobs report -o docs/results.md

## sweep: every observer on 24 seeded variations per plant, each truth against Radau, both
##        cores (docs/sweep.md)
sweep: $(STAMP)
	$(BIN)/railobs sweep --cases 24 --radau --markdown docs/sweep.md --figures docs/figures

## figures: regenerate the committed figures and the parameter table under docs/
FIGURES := paper1-case1 paper2-wet-120 paper3-case1 paper3-case2
figures: $(STAMP)
	mkdir -p $(RUN_DIR) docs/figures
	for s in $(FIGURES); do \
		$(BIN)/railobs-sim run $$s -q -o $(RUN_DIR)/$$s.npz --plot docs/figures/$$s.png || exit 1; \
	done
	{ echo "# Plant parameters and where they come from"; echo; \
	  echo "Generated by \`railobs params\` (\`make figures\`); the files are under \`railobs/src/railobs/params/\`."; \
	  $(BIN)/railobs params; } > docs/parameters.md

clean:
	rm -rf $(VENV) $(RUN_DIR)
