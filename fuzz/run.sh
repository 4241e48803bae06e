#!/usr/bin/env bash
# Builds weldsight's cargo-fuzz targets and runs each in turn from its seed
# corpus (fuzz/corpus/<target>), growing a scratch corpus; the first crash
# stops the run with a failing status and its reproducer in
# fuzz/artifacts/<target>/. docs/fuzzing.md describes the targets.
#
#   fuzz/run.sh                        # CI: 20 s per target
#   fuzz/run.sh -runs=1000000          # long: 10^6 executions per target
#   fuzz/run.sh -max_total_time=60 bead joint
#
# WELDSIGHT_FUZZ_CORPUS=DIR keeps the grown corpora in DIR/<target> instead
# of a temporary directory. WELDSIGHT_FUZZ_SEED=N fixes libFuzzer's random
# seed (CI sets it, so that a run can be repeated); unset, each run differs. cargo-fuzz passes nightly flags (-Z, sanitizer);
# RUSTC_BOOTSTRAP=1 lets the stable toolchain take them.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
export RUSTC_BOOTSTRAP=1
# The fuzz build keeps to its own target dir, fuzz/target (cargo-fuzz's default).
unset CARGO_TARGET_DIR

limit="${1:--max_total_time=20}"
shift || true
targets=("$@")
if [ "${#targets[@]}" -eq 0 ]; then
    mapfile -t targets < <(cargo fuzz list)
fi

scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
grown_root="${WELDSIGHT_FUZZ_CORPUS:-$scratch}"
seed_flag=()
if [ -n "${WELDSIGHT_FUZZ_SEED:-}" ]; then
    seed_flag=("-seed=$WELDSIGHT_FUZZ_SEED")
fi

printf '+ cargo fuzz build\n'
cargo fuzz build
for t in "${targets[@]}"; do
    mkdir -p "$grown_root/$t"
    printf '+ cargo fuzz run %s (%s)\n' "$t" "$limit"
    # -malloc_limit_mb: no single allocation over 512 MiB (the targets'
    # images are at most 192x144; a bigger one is a size not checked first).
    cargo fuzz run "$t" "$grown_root/$t" "fuzz/corpus/$t" -- \
        "$limit" "${seed_flag[@]}" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=512 -print_final_stats=1
done
