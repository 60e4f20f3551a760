# Two commands set everything up on a fresh machine:
#   make studio   -> .venv (created on first use), then the studio on the shipped defaults
#   make test     -> .venv with test extras, Debian chromium for browser tests, then pytest
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# The CPU wheel. A GPU user: make TORCH="torch==2.13.0 --index-url <PyTorch's CUDA wheel index>"
TORCH ?= torch==2.13.0
PYTEST_ARGS ?= --durations=15

.PHONY: studio test test-all install clean-venv checkpoint system-deps

$(BIN)/.installed: pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q $(TORCH)
	$(BIN)/pip install -q -e '.[test]'
	touch $@

install: $(BIN)/.installed

# make studio HOST=0.0.0.0 PORT=9000: where the studio listens (default this machine only, 8080)
HOST ?= 127.0.0.1
PORT ?= 8080
studio: $(BIN)/.installed
	$(BIN)/discoforcing studio --host $(HOST) --port $(PORT)

# Debian packages for the browser tests (chromium), sound (libportaudio2) and the microphone
# test's PulseAudio null sink; one apt-get call, only for what is missing.
SYSTEM_PACKAGES := chromium libportaudio2 pulseaudio pulseaudio-utils alsa-utils libasound2-plugins
system-deps:
	@missing=""; for p in $(SYSTEM_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	  else echo "note: install$$missing for the browser and microphone tests"; fi; fi

test: $(BIN)/.installed system-deps
	$(BIN)/python -m pytest -q $(PYTEST_ARGS)

test-all: $(BIN)/.installed system-deps
	$(BIN)/python -m pytest -q -m '' $(PYTEST_ARGS)

# The shipped checkpoint, from scratch: real dance -> corpus (people's moves on synthesized
# music) -> VAE -> VQ-PAE -> DF (both encoders) -> the rollout fine-tune of df_vqpae -> AR
# baseline. About 70 minutes on a 2-core CPU (stages are wall-clock budgeted; a GPU trains more
# steps in the same budget: add DEVICE=cuda). MOVES is the G1 Moves folder (CC BY 4.0, published
# at github.com/experientialtech/g1-moves); only its train half enters the corpus.
# MOVES=procedural makes the procedural-move corpus of earlier releases (the baseline).
DEVICE ?= auto
MOVES ?=
BUDGET ?= 1.0
# RECORDED=1 adds recorded songs (Debian game-music packages, fetched into data/music, never
# committed) to the corpus: the train packages join training, nexuiz-music and
# fretsonfire-songs-muldjord are held out as split recorded_test. The shipped checkpoint was
# trained without them (RECORDED=0), so the default keeps reproducing it; trained with them the
# recipe danced worse to both kinds of music (docs/experiments/recorded_music.md).
RECORDED ?= 0
CKPT_FILES := vae.safetensors vae.json feature_norm.safetensors latent_norm.safetensors \
	music.safetensors music.json df_vqpae.safetensors df_vqpae.json df_librosa.safetensors df_librosa.json \
	ar.safetensors ar.json
checkpoint: $(BIN)/.installed
	@if [ -z "$(MOVES)" ]; then \
	  echo "make checkpoint needs real dance to cut moves from: MOVES=DIR, the G1 Moves folder"; \
	  echo "(CC BY 4.0, published at github.com/experientialtech/g1-moves; its dance/ CSVs are what is read)."; \
	  echo "MOVES=procedural trains on the procedural move library instead (the baseline)."; exit 2; fi
	@if [ "$(MOVES)" = procedural ]; then \
	  $(BIN)/discoforcing data synth --out data/corpus --minutes 60 --seed 0 --jobs 2; \
	else \
	  $(BIN)/discoforcing data import-g1moves --src "$(MOVES)" --out data/g1moves && \
	  $(BIN)/discoforcing data synth --out data/corpus --minutes 60 --seed 0 --jobs 2 --moves data/g1moves; fi
	@if [ "$(RECORDED)" = 1 ]; then \
	  $(BIN)/discoforcing data fetch-music --cache data/music && \
	  $(BIN)/discoforcing data import-music --src data/music --out data/corpus --append --test-split recorded_test --jobs 2; fi
	$(BIN)/discoforcing train all --data data/corpus --out runs/default --preset default --device $(DEVICE) --budget-scale $(BUDGET)
	mkdir -p assets/checkpoints/default docs/training
	cd runs/default && cp $(CKPT_FILES) ../../assets/checkpoints/default/
	cp runs/default/music_metrics.json docs/training/music.json
	for d in runs/default/train_*; do n=$$(basename $$d); cp $$d/report.json docs/training/$$n.json; cp $$d/loss.png docs/training/$$n.png 2>/dev/null || true; done

clean-venv:
	rm -rf $(VENV)
