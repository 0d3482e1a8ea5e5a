# Two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test bench venv clean chromium imagej validate

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	@touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/tomocompare demo -o demo/

# The report test renders the HTML in headless Chromium (Debian's package). Installed here when
# missing; where it cannot be installed the test is skipped and says why (pytest -ra lists it).
chromium:
	@command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 || \
	  { command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ] && \
	    apt-get update -qq >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; } || \
	  echo "note: chromium not installed; the HTML render test will be skipped"

# The Fiji-equivalence tests run Debian's ImageJ headless under xvfb-run; installed here when missing, skipped
# with the reason where it cannot be installed.
imagej:
	@{ command -v imagej >/dev/null 2>&1 || [ -f /usr/share/java/ij.jar ]; } && command -v xvfb-run >/dev/null 2>&1 || \
	  { command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ] && \
	    apt-get update -qq >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq imagej xvfb xauth >/dev/null; } || \
	  echo "note: imagej/xvfb not installed; the Fiji-equivalence tests will be skipped"

test: $(STAMP) chromium imagej
	$(PY) -m pytest -q -ra

# The model next to the study (VALIDATION.md): half-size box, 3 seeds, the interpretations compared.
validate: $(STAMP)
	$(VENV)/bin/tomocompare validate-model -o validation/half/ --scale 0.5 --seeds 3 \
	  --compare model.thermal_noise=on --compare model.engulfment=sphere --compare model.drag=stokes \
	  --compare model.lateral_boundaries=periodic --compare model.drag=stokes+model.lateral_boundaries=periodic

bench: $(STAMP)
	$(VENV)/bin/tomocompare bench --quick

clean:
	rm -rf $(VENV) demo build *.egg-info
