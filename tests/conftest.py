import sys
from pathlib import Path

# make `tests.clib` importable as `clib` and the packages importable from a plain checkout
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

# the tests run the Exudyn build users get (plant_exudyn.engine: fast unless EXUDYN_MODULE says
# otherwise), whichever test module imports exudyn first
import plant_exudyn  # noqa: E402, F401
