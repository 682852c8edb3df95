# The commands a user types. Every target that builds runs the idempotent setup first.
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
CARGO_ENV := . scripts/env.sh &&
DEMO_RUN ?= runs/demo
DEMO_ITERATIONS ?= 20

.PHONY: setup build demo test lint bench fmt

## Install the pinned libtorch, and the gRPC client of the README tests, into the cache (once;
## then a no-op).
setup:
	@scripts/setup.sh
	@scripts/setup-grpc-client.sh

## Release build of every binary.
build: setup
	$(CARGO_ENV) cargo build --release --workspace

## The main job: a local multi-process training (reward server, learner, 2 actors over shared
## memory) on the built-in synthetic data (synthesised on first use), a few minutes on 2 cores.
demo: setup
	$(CARGO_ENV) cargo build --release -p foundobj -p foundobj-torch -p reward-server -p learner -p actor
	rm -rf $(DEMO_RUN)
	target/release/foundobj train --out $(DEMO_RUN) --iterations $(DEMO_ITERATIONS) --eval-every 10

## The whole test suite (unit, integration, fixtures, CLI).
test: setup validate-deploy fuzz-smoke
	$(CARGO_ENV) cargo test --workspace --no-fail-fast

## The deploy/ manifests: yamllint, kustomize + strict schema validation, offline.
.PHONY: validate-deploy
validate-deploy:
	@scripts/validate-deploy.sh

## Formatting and lints, as CI would want them.
lint: setup
	cargo fmt --all -- --check
	$(CARGO_ENV) cargo clippy --workspace --all-targets -- -D warnings

## Criterion benchmarks of the kernels.
bench: setup
	$(CARGO_ENV) cargo bench --workspace

fmt:
	cargo fmt --all

## Every fuzz target for a bounded short time (scripts/fuzz.sh: FUZZ_SECONDS per target, default
## 20; installs cargo-fuzz once). Longer: make fuzz-smoke FUZZ_SECONDS=600.
.PHONY: fuzz-smoke
fuzz-smoke: setup
	@scripts/fuzz.sh
