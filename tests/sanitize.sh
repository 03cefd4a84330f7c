#!/usr/bin/env bash
# Second CI stage: the controller FMUs built with AddressSanitizer + UndefinedBehaviorSanitizer
# (fmu_controller/build.py, FMU_CONTROLLER_SANITIZE=1; any finding aborts the process) and run
# through the FMI tests, the fuzz suite, the leak driver and a 1 s co-simulation.  The
# co-simulation master's compiled exchange (cosim/c/exchange.c) and the plant's kernel are built
# the same way: tests/exchange_test.py drives every return code of the exchange, the
# co-simulations its normal path.
#
# Python itself is not ASan-built, so the sanitizer runtime of the compiler that builds the
# FMUs is preloaded; leak detection is off inside Python (its own allocations at exit would be
# reported) -- the FMU's leaks are checked by tests/fmu_leak_test.py (RSS, and LeakSanitizer
# on its stand-alone C driver, which is not a Python process).
# libstdc++ is preloaded too: ASan's __cxa_throw interceptor needs it present at start-up
# (matplotlib's C++ extension throws during import in the co-simulation).
# Usage: tests/sanitize.sh [python]   (default: .venv/bin/python, else python3)
#        SANITIZE_STAGES="pytest cosim" (default both) selects the stages.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${1:-${PYTHON_BIN:-}}
if [ -z "$PY" ]; then
    if [ -x .venv/bin/python ]; then PY=.venv/bin/python; else PY=python3; fi
fi
export CC=${CC:-gcc}
ASAN_RT=$("$CC" -print-file-name=libasan.so)
if [ ! -e "$ASAN_RT" ]; then
    echo "sanitize.sh: $CC has no libasan.so ($ASAN_RT); install the compiler's ASan runtime (Debian: libasan8)" >&2
    exit 1
fi
STDCXX_RT=$("$CC" -print-file-name=libstdc++.so)
PRELOAD="$ASAN_RT"
if [ -e "$STDCXX_RT" ]; then PRELOAD="$ASAN_RT $STDCXX_RT"; fi
STAGES=${SANITIZE_STAGES:-pytest cosim}
WORK=$(mktemp -d "${TMPDIR:-/tmp}/fmu-sanitize.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
export FMU_CONTROLLER_SANITIZE=1
export FMU_CONTROLLER_CACHE="$WORK/cache"     # sanitized FMUs never mix with release ones
export FMU_SANITIZE_RUNTIME="$ASAN_RT"        # read by fmu_leak_test (its C driver)
# Reports also go to files: pytest captures stderr and loses it when a finding aborts.
export ASAN_OPTIONS=detect_leaks=0:abort_on_error=1:halt_on_error=1:detect_stack_use_after_return=1:log_path=$WORK/asan
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1:log_path=$WORK/ubsan
report() {
    echo "sanitize.sh: FAILED ($1); sanitizer reports:" >&2
    cat "$WORK"/asan.* "$WORK"/ubsan.* 2>/dev/null >&2 || echo "(none written)" >&2
    exit 1
}
export FUZZ_EXAMPLES=${FUZZ_EXAMPLES:-}

if [[ " $STAGES " == *" pytest "* ]]; then
echo "== sanitize: FMI tests, fuzz suite, leak test, compiled exchange (ASan + UBSan, preload $PRELOAD)"
# Deselected: tests that interpose malloc themselves or inspect the binary's linkage and
# exports, which the sanitizer runtime changes by design.
LD_PRELOAD="$PRELOAD" "$PY" -m pytest -q -p no:cacheprovider \
    tests/fmi_wrapper_test.py tests/fmu_test.py tests/fmu_fuzz_test.py tests/fmu_leak_test.py tests/exchange_test.py \
    -k "not no_heap_allocation and not only_fmi_functions_are_exported and not prebuilt" || report "pytest"
fi

if [[ " $STAGES " == *" cosim "* ]]; then
for SCEN in paper-position-only three-finger-position-only; do
    for FMI in 2 3; do
        echo "== sanitize: 1 s co-simulation $SCEN, FMI $FMI"
        LD_PRELOAD="$PRELOAD" "$PY" -m cosim run "$SCEN" --fmi "$FMI" --t-end 1.0 --no-plots --quiet \
            --out "$WORK/run_${SCEN}_$FMI" || report "cosim run $SCEN"
        "$PY" - "$WORK/run_${SCEN}_$FMI" <<'PYEOF'
import json, sys, pathlib
s = json.loads((pathlib.Path(sys.argv[1]) / "summary.json").read_text())
assert s["status"] == "ok" and s["t_reached"] >= 1.0 - 1e-9, s
print("co-simulation ok, t_reached =", s["t_reached"])
PYEOF
    done
done
fi
echo "== sanitize: clean"
