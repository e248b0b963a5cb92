#!/usr/bin/env bash
# Fuzzes the engine's frame checks, the C ABI, the shared-memory header and the model contract
# with cargo-fuzz (libFuzzer), each target for N seconds (default 60), and fails on any crash,
# timeout or out-of-memory. The committed seed corpus (fuzz/corpus/<target>/) is read, never
# written: what a run finds goes to $DFINENET_FUZZ_WORK (default /var/tmp/dfinenet-fuzz), and
# a crashing input to its artifacts/<target>/ folder (docs/testing.md, "Fuzzing").
#
#   bash scripts/fuzz.sh [seconds-per-target] [target ...]
#   DFINENET_FUZZ_SANITIZER=none bash scripts/fuzz.sh 600 frame_engine
set -euo pipefail
cd "$(dirname "$0")/.."

secs="${1:-60}"
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  targets=(frame_engine ffi_process shm_frame model_contract)
fi
# Instrumented artifacts never share a target directory with the main build.
export CARGO_TARGET_DIR="${DFINENET_FUZZ_TARGET_DIR:-/var/tmp/dfinenet-fuzz-target}"
# cargo-fuzz passes -Z flags (sanitizer, coverage passes); RUSTC_BOOTSTRAP lets the stable
# toolchain accept them, so no nightly toolchain is needed.
export RUSTC_BOOTSTRAP=1
sanitizer="${DFINENET_FUZZ_SANITIZER:-address}"
work="${DFINENET_FUZZ_WORK:-/var/tmp/dfinenet-fuzz}"
triple="$(rustc -vV | sed -n 's/^host: //p')"

if ! cargo fuzz --version >/dev/null 2>&1; then
  cargo install cargo-fuzz --locked --version 0.13.2
fi
# The fuzz workspace builds the main crates with exactly the main workspace's dependency
# versions: its lock file (not committed) is the main Cargo.lock, to which cargo adds the
# fuzz-only packages (libfuzzer-sys, pinned in fuzz/Cargo.toml, and its own dependencies).
cp Cargo.lock fuzz/Cargo.lock

# Cargo keys the artifacts of path packages (ours, and the patched tract-extra that tract-onnx
# depends on) by the checkout's path, so every clone at a new path would add a full
# instrumented build beside the old ones and fill the disk. The directory remembers the
# checkout it was built from and starts empty for another one.
stamp="$CARGO_TARGET_DIR/dfinenet-checkout"
if [ -d "$CARGO_TARGET_DIR" ] && [ "$(cat "$stamp" 2>/dev/null)" != "$PWD" ]; then
  echo "fuzz: $CARGO_TARGET_DIR was built from another checkout ($(cat "$stamp" 2>/dev/null || echo unknown)); clearing it"
  rm -rf "$CARGO_TARGET_DIR"
fi
mkdir -p "$CARGO_TARGET_DIR"
echo "$PWD" >"$stamp"

mkdir -p "$work"
start=$(date +%s)
if ! cargo fuzz build --sanitizer "$sanitizer" >"$work/build.log" 2>&1; then
  tail -40 "$work/build.log"
  exit 1
fi
echo "fuzz build (sanitizer $sanitizer): $(($(date +%s) - start)) s (log: $work/build.log)"

status=0
summary=()
for t in "${targets[@]}"; do
  bin="$CARGO_TARGET_DIR/$triple/release/$t"
  mkdir -p "$work/corpus/$t" "$work/artifacts/$t"
  log="$work/$t.log"
  echo "=== $t: ${secs} s (new corpus: $work/corpus/$t; log: $log)"
  # The first folder takes new inputs; the committed seeds are only read.
  set +e
  "$bin" "$work/corpus/$t" "fuzz/corpus/$t" \
    -max_total_time="$secs" -timeout=30 -rss_limit_mb=4096 -print_final_stats=1 \
    -artifact_prefix="$work/artifacts/$t/" >"$log" 2>&1
  rc=$?
  set -e
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | cut -d' ' -f2)
  corpus=$(find "$work/corpus/$t" -type f | wc -l)
  line="$t: rc $rc, ${execs:-?} execs (${rate:-?}/s), coverage ${cov:-?} edges, $corpus inputs in $work/corpus/$t"
  summary+=("$line")
  if [ "$rc" -ne 0 ]; then
    status=1
    echo "FAIL $line"
    grep -E 'ERROR: |panicked at|SUMMARY: |Test unit written to|^    #[0-9]+ ' "$log" | head -40 || true
  fi
done
echo
printf '%s\n' "${summary[@]}"
if [ "$status" -ne 0 ]; then
  echo "fuzz: a target crashed; the input is in $work/artifacts/<target>/, reproduce with"
  echo "  $CARGO_TARGET_DIR/$triple/release/<target> <input>"
fi
exit "$status"
