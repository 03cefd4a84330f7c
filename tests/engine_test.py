"""Which Exudyn build the plant runs on (plant_exudyn.engine): fast by default, the user's choice wins.

Each case runs in a fresh interpreter, because Exudyn picks its compiled module once per process.
The expected module comes from this test's own reading of the CPU flags (``/proc/cpuinfo``): the
fast build needs AVX2.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PROBE = """
import json, sys
import plant_exudyn
from plant_exudyn.engine import module_name
name = module_name()  # imports exudyn through plant_exudyn.engine.load_exudyn
import exudyn
print(json.dumps({"module": name, "compiled": exudyn._compiledModuleName}))
"""


def _probe(env_value: str | None, code: str = PROBE) -> tuple[dict, str]:
    env = {k: v for k, v in os.environ.items() if k != "EXUDYN_MODULE"}
    if env_value is not None:
        env["EXUDYN_MODULE"] = env_value
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    lines = out.stdout.strip().splitlines()
    return json.loads(lines[-1]), out.stdout


def _cpu_has_avx2() -> bool:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("flags"):
            return "avx2" in line.split()
    return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the CPU flags from /proc/cpuinfo")
def test_default_is_the_fast_build_where_the_cpu_has_avx2():
    got, stdout = _probe(None)
    avx2 = _cpu_has_avx2()
    assert got["module"] == ("fast" if avx2 else "standard")
    assert got["compiled"] == ("exudynCPPfast" if avx2 else "exudynCPP")
    # Exudyn's own import note is not printed on a command's stdout
    assert "Imported exudyn" not in stdout


@pytest.mark.parametrize("value", ["standard", "0", ""])
def test_environment_variable_other_than_fast_selects_the_standard_build(value):
    got, _ = _probe(value)
    assert got["module"] == "standard" and got["compiled"] == "exudynCPP"


def test_choice_in_code_wins():
    code = "import sys; sys.exudynFast = False\n" + PROBE
    got, _ = _probe(None, code)
    assert got["module"] == "standard"


def test_exudyn_imported_first_keeps_its_module():
    code = "import exudyn\n" + PROBE
    got, _ = _probe(None, code)
    assert got["module"] == "standard"  # plant_exudyn does not (cannot) switch an imported Exudyn


def test_run_summary_records_the_engine(tmp_path):
    code = ("import json\nfrom cosim.master import run_scenario\n"
            "r = run_scenario('paper-position-only', t_end=0.005, plots=False)\n"
            "print(json.dumps({'engine': r.summary['plant_engine']}))\n")
    got, _ = _probe("standard", code)
    import exudyn

    assert got["engine"] == f"exudyn {exudyn.__version__} (standard)"
