import sys
from pathlib import Path

# make `tests.clib` importable as `clib` and the packages importable from a plain checkout
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
