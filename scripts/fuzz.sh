#!/usr/bin/env bash
# Builds the cargo-fuzz targets of fuzz/ (libFuzzer, nightly) and runs each for a bounded time,
# its corpus seeded from fuzz/seeds/<target>/ (and fixtures/meshes/ for the PLY reader).
#
#   scripts/fuzz.sh [TARGET...]        every target when none is named
#   FUZZ_SECONDS=600 scripts/fuzz.sh   longer runs (default 20 s per target)
#
# Installs cargo-fuzz (pinned) into ${FOUNDOBJ_CACHE:-~/.cache/foundobj}/cargo-fuzz once.
# Corpora grow in fuzz/corpus/<target>/ (kept between runs); a crash stops the script, its
# input lands in fuzz/artifacts/<target>/ (replay: cargo +nightly fuzz run TARGET FILE).
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/env.sh

CARGO_FUZZ_VERSION=0.13.2
TOOLCHAIN=${FUZZ_TOOLCHAIN:-nightly}
SECONDS_PER_TARGET=${FUZZ_SECONDS:-20}
ALL_TARGETS=(ply scene_file importers reward_request trajectory_batch)
# Optimised, with debug assertions and overflow checks (-a) and the address sanitizer;
# 16 codegen units build the large dependencies (tonic, tch) much faster than cargo-fuzz's 1.
BUILD_FLAGS=(--sanitizer address --debug-assertions --codegen-units 16)

cache=${FOUNDOBJ_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/foundobj}
root=$cache/cargo-fuzz
if ! "$root/bin/cargo-fuzz" --version 2>/dev/null | grep -q " $CARGO_FUZZ_VERSION\$"; then
  echo "fuzz: installing cargo-fuzz $CARGO_FUZZ_VERSION into $root"
  cargo install cargo-fuzz --locked --version "$CARGO_FUZZ_VERSION" --root "$root" --force
fi
export PATH="$root/bin:$PATH"
if ! rustup run "$TOOLCHAIN" rustc --version >/dev/null 2>&1; then
  rustup toolchain install "$TOOLCHAIN" --profile minimal
fi

targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=("${ALL_TARGETS[@]}")

start=$(date +%s)
# Every target at once: one build serves all the runs below.
cargo "+$TOOLCHAIN" fuzz build "${BUILD_FLAGS[@]}"
built=$(date +%s)
echo "fuzz: build $((built - start)) s"

for t in "${targets[@]}"; do
  seeds=(fuzz/seeds/"$t")
  extra=()
  case $t in
    ply) seeds+=(fixtures/meshes); extra+=(-max_len=65536) ;;
    scene_file) extra+=(-max_len=65536) ;;
    *) extra+=(-max_len=8192) ;;
  esac
  mkdir -p fuzz/corpus/"$t"
  log=$(mktemp)
  if ! cargo "+$TOOLCHAIN" fuzz run "${BUILD_FLAGS[@]}" "$t" fuzz/corpus/"$t" "${seeds[@]}" -- \
      -max_total_time="$SECONDS_PER_TARGET" -timeout=10 -rss_limit_mb=4096 \
      -print_final_stats=1 "${extra[@]}" >"$log" 2>&1; then
    tail -n 60 "$log"
    rm -f "$log"
    echo "fuzz: $t FAILED (input saved under fuzz/artifacts/$t/)" >&2
    exit 1
  fi
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -n 1)
  corpus=$(find fuzz/corpus/"$t" -type f | wc -l)
  echo "fuzz: $t ok: ${execs:-?} executions in ${SECONDS_PER_TARGET} s (${rate:-?}/s), corpus $corpus"
  rm -f "$log"
done
echo "fuzz: total $(( $(date +%s) - start )) s"
