# The two commands of the README: `make demo` (m2p-eval demo: the whole study on the built-in
# synthetic data, with simulated raters) and `make test`. Both set everything up first.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# A CPU build of this torch lies on these machines' disk; elsewhere pip fetches it.
TORCH ?= torch==2.13.0
DEMO ?= demo
# import-video's pose estimation: MediaPipe 0.10.14, the last release whose wheel ships its pose
# models (later ones download them at run time, which fails offline). Installed without its own
# dependencies, whose opencv-contrib-python would replace the headless OpenCV the project uses;
# these are the ones it needs.
MEDIAPIPE ?= mediapipe==0.10.14
MEDIAPIPE_DEPS ?= absl-py flatbuffers "protobuf>=4.25.3,<5"

# pytest with bytecode written (some shells set PYTHONDONTWRITEBYTECODE): its rewritten test
# modules are then cached in __pycache__, and a later run collects in half the time.
PYTEST := PYTHONDONTWRITEBYTECODE= $(BIN)/python -m pytest

.PHONY: setup setup-test demo test test-quick lint docs bench screenshots clean

# What the product and its demo use: FluidSynth (the script adds it where missing), the fonts of
# the participants' languages, the package with its mixed model and MediaPipe. No browser, no
# database server: those are the tests' (setup-test).
setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml scripts/install-system-packages.sh
	scripts/install-system-packages.sh \
	  fonts-ipafont-gothic:/usr/share/fonts/opentype/ipafont-gothic/ipag.ttf
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check "$(TORCH)"
	$(BIN)/python -m pip install -q --disable-pip-version-check -e '.[mixed]'
	$(BIN)/python -m pip install -q --disable-pip-version-check --no-deps "$(MEDIAPIPE)"
	$(BIN)/python -m pip install -q --disable-pip-version-check $(MEDIAPIPE_DEPS)
	touch $@

# What the tests add: three browser engines (Chromium, Firefox ESR, WebKitGTK under Xvfb with
# GStreamer's decoders), a PostgreSQL server, and the test packages (pytest, ruff, Playwright,
# Selenium).
setup-test: $(VENV)/.test-installed

$(VENV)/.test-installed: $(VENV)/.installed
	scripts/install-system-packages.sh chromium postgresql:pg_ctlcluster \
	  firefox-esr webkit2gtk-driver:WebKitWebDriver xvfb:Xvfb \
	  gstreamer1.0-libav:dpkg gstreamer1.0-plugins-good:dpkg
	$(BIN)/python -m pip install -q --disable-pip-version-check -e '.[test,mixed]'
	touch $@

demo: setup
	$(BIN)/m2p-eval demo --out $(DEMO)

# Three workers (pytest-xdist) on two cores, a test file each at a time: the suite spends much
# of its time waiting on browsers, servers and clips played in real time, so a third worker
# runs while two wait (measured: 514 s with two workers, 409 s with three).
test: setup-test lint docs
	$(PYTEST) -n 3 --dist loadfile

# The quick lane while you work: every module but the slow tests (the demo, the survey under load,
# the browser, the paper's experiments, the longest trainings and renderings); two
# workers as make test. make test remains the whole suite, what CI runs.
test-quick: setup-test lint
	$(PYTEST) -m "not slow" -q -n 2

lint: setup-test
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# The documentation site from docs/ (mkdocs.yml), every warning an error: a broken link or
# anchor fails; built into a temporary folder and removed
docs: setup-test
	site=$$(mktemp -d) && NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict -q -d "$$site"; \
	  status=$$?; rm -rf "$$site"; exit $$status

bench: setup-test
	$(BIN)/m2p-eval bench model
	$(BIN)/m2p-eval bench survey

# The survey's pages at laptop and phone size in both languages, and the trial page in Chromium,
# Firefox and WebKit at five window sizes, as the browser tests see them, into docs/screenshots/.
screenshots: setup-test
	M2P_UPDATE_SCREENSHOTS=1 $(BIN)/python -m pytest tests/survey/test_browser.py tests/survey/test_engines.py -q

clean:
	rm -rf $(VENV) $(DEMO) .pytest_cache .ruff_cache *.egg-info
