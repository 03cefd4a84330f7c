"""Instructions per macro step of the co-simulation loop and of Exudyn's ``SolveSteps`` (callgrind).

The shared machine's speed moves by up to 2x within seconds; the number of instructions a run
executes does not.  This prints, per macro step of each scenario, the instructions of the whole
process, those inside ``SolveSteps`` (inclusive), inside the FMU's doStep and its set / get, and
the ratio whole / ``SolveSteps``: the instruction-count counterpart of ``cosim bench``'s
``overhead_ratio`` (which it tracks within a few percent, docs/cosim.md).

Usage::

    python benchmarks/instruction_counts.py                      # paper-position-only, object-push
    python benchmarks/instruction_counts.py --scenario object-push --short 0.2 --long 0.7

Method: two runs of each scenario under ``valgrind --tool=callgrind`` (``--short`` and
``--long`` seconds of simulated time, started together on the machine's cores); the
difference of the two counts divided by the difference of their macro steps leaves out start-up
and shut-down.  Needs ``valgrind`` and ``callgrind_annotate`` (Debian: ``apt-get install
valgrind``); prints, never asserts.
"""
from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

RUN = """
import sys
import plant_exudyn  # first: it selects Exudyn's build (plant_exudyn/engine.py)
from cosim.master import run_scenario
r = run_scenario(sys.argv[1], t_end=float(sys.argv[2]), plots=False)
if not r.ok:
    raise SystemExit(f"run failed: {r.summary['failure']}")
"""

#: Inclusive counts reported besides the total: label -> pattern of the function's name.
FUNCTIONS = {
    "SolveSteps": r"MainSolverBase::SolveSteps\(",
    "FMU doStep": r":fmi[23]DoStep \[",
    "FMU set/get": r":fmi(2SetReal|2GetReal|3SetFloat64|3GetFloat64) \[",
}


def _callgrind(scenario: str, t_end: float, out: Path) -> dict[str, int]:
    """Total and inclusive counts of one run."""
    subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable, "-c", RUN,
                    scenario, repr(t_end)], check=True, capture_output=True, text=True, cwd=ROOT)
    text = out.read_text(errors="replace")
    total = int(re.search(r"^(?:summary|totals): (\d+)", text, re.M).group(1))
    ann = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(out)], check=True,
                         capture_output=True, text=True).stdout
    counts = {"total": total}
    for label, pat in FUNCTIONS.items():
        counts[label] = sum(int(m.group(1).replace(",", "")) for line in ann.splitlines()
                            if re.search(pat, line) and (m := re.match(r"\s*([\d,]+) ", line)))
    return counts


def measure(scenario: str, t_short: float, t_long: float) -> dict[str, float]:
    """Instructions per macro step (differences of a short and a long run)."""
    from cosim.scenario import load_scenario

    H = load_scenario(scenario).macro_step
    steps = round((t_long - t_short) / H)
    with tempfile.TemporaryDirectory(prefix="cosim-instr-") as tmp, ThreadPoolExecutor(2) as pool:
        a, b = pool.map(lambda t: _callgrind(scenario, t, Path(tmp) / f"cg_{t}.out"), (t_short, t_long))
    per = {k: (b[k] - a[k]) / steps for k in a}
    per["ratio"] = per["total"] / per["SolveSteps"]
    return per


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", action="append", help="scenario name (repeatable; default: paper-position-only and object-push)")
    ap.add_argument("--short", type=float, default=None, help="simulated time of the short run, s (default 0.05 at H <= 0.125 ms, else 0.2)")
    ap.add_argument("--long", type=float, default=None, help="simulated time of the long run, s (default 0.3 / 0.7)")
    args = ap.parse_args(argv)
    missing = [t for t in ("valgrind", "callgrind_annotate") if shutil.which(t) is None]
    if missing:
        print(f"instruction_counts: needs {' and '.join(missing)} (Debian: apt-get install valgrind)", file=sys.stderr)
        return 2
    from cosim.scenario import load_scenario

    print(f"{'scenario':24s} {'per macro step':>14s} {'SolveSteps':>11s} {'FMU doStep':>11s} {'FMU set/get':>11s} {'ratio':>6s}")
    for name in args.scenario or ["paper-position-only", "object-push"]:
        fine = load_scenario(name).macro_step <= 1.25e-4
        t_short = args.short if args.short is not None else (0.05 if fine else 0.2)
        t_long = args.long if args.long is not None else (0.3 if fine else 0.7)
        r = measure(name, t_short, t_long)
        print(f"{name:24s} {r['total']:14,.0f} {r['SolveSteps']:11,.0f} {r['FMU doStep']:11,.0f} {r['FMU set/get']:11,.0f} "
              f"{r['ratio']:6.3f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
