"""The settled operating point of ``cosim linearize`` (no ``--t-op``): docs/stability.md, "Operating point"."""
import json

import numpy as np
import pytest

from cosim.analysis.loops import closed_loop_matrix
from cosim.analysis.modes import modes
from cosim.analysis.operating_point import Settling, operating_point
from cosim.analysis.report import UNSTABLE_LIMIT

#: Modes slower than this (rad/s) are the free null-space creep manifold, not "fast dynamics".
SLOW = 2.0


@pytest.fixture(scope="module")
def paper_settled():
    """paper-position-only exactly as specified, linearized where it settles (the command's default)."""
    from cosim.analysis.scenario_linearization import linearize_scenario
    return linearize_scenario("paper-position-only", settle=Settling())


def test_settled_point_meets_the_residual_bound(paper_settled):
    loop, sc = paper_settled
    op = loop.info["operating_point"]
    print(f"paper settled at t = {op['t']:g} s, residual {op['residual_acceleration_inf']:.3g}, "
          f"window max {op['max_residual_in_window']:.3g}, bound {op['bound']:g}, {op['iterations']} checks")
    assert op["converged"] and "reason" not in op
    assert op["t"] == loop.info["t_op"] > 0.0
    assert op["residual_acceleration_inf"] <= op["bound"] and op["max_residual_in_window"] <= op["bound"]
    # independent oracle: the plant's own continuous rate (Exudyn's M^-1 r) at the linearization point
    xd = loop.plant.xdot0
    assert np.max(np.abs(xd[xd.size // 2:])) <= op["bound"]


def test_paper_object_poles_by_default(paper_settled):
    loop, _ = paper_settled
    w = np.linalg.eigvals(closed_loop_matrix(loop))
    for a in np.roots([3.0, 30.0, 200.0]):  # -5 +- 6.455j (docs/architecture.md erratum)
        err = np.sort(np.abs(w - a) / abs(a))[:3]  # x, y, z
        print(f"object poles near {a:.4f}: rel. errors {np.round(err, 4)}")
        assert np.all(err < 0.02)


def test_paper_poles_above_the_limit_are_named_slow_null_space_modes(paper_settled):
    """Fast modes are stable; what is above 0.5 1/s is the slow free null-space creep, and it is named."""
    loop, _ = paper_settled
    ms = modes(loop)
    fast = [e["s"][0] for e in ms if e["wn_rad_s"] >= SLOW]
    print(f"paper settled: max Re of modes faster than {SLOW} rad/s {max(fast):.3f} 1/s; all modes "
          f"{ms[0]['s'][0]:.3f} 1/s")
    assert max(fast) <= UNSTABLE_LIMIT
    above = [e for e in ms if e["s"][0] > UNSTABLE_LIMIT]
    assert all(e["wn_rad_s"] < SLOW and e["label"].startswith("null-space joints") for e in above)


def test_no_settled_point_is_reported_and_the_null_space_creep_really_grows():
    """With a bound the run cannot meet: converged False with the reason, no exception.  The same run
    shows that the slow unstable null-space modes are real: its residual acceleration grows by e^(>0.5 t)."""
    st = Settling(bound=1e-6, t_max=2.6)
    op = operating_point("paper-position-only", settle=st)
    try:
        info = op.info
    finally:
        op.close()
    assert info["converged"] is False and "did not stay below 1e-06" in info["reason"]
    assert info["t"] == pytest.approx(2.6)
    h = dict(st.history)
    t1, t2 = min(h, key=lambda t: abs(t - 2.0)), max(h)
    rate = np.log(h[t2] / h[t1]) / (t2 - t1)
    print(f"paper: residual acceleration {h[t1]:.3g} at {t1:.2f} s -> {h[t2]:.3g} at {t2:.2f} s: growth {rate:.3f} 1/s")
    assert rate > UNSTABLE_LIMIT


def test_linearize_command_without_settled_point(tmp_path, capsys):
    from cosim.cli import main
    argv = ["linearize", "paper-position-only", "--out", str(tmp_path), "--no-plots", "--no-labels",
            "--fmi", "2", "--settle-time", "0.05"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "no settled operating point" in err and "Traceback" not in err
    op = json.loads((tmp_path / "poles.json").read_text())["operating_point"]
    assert op["converged"] is False and op["t"] == pytest.approx(0.05) and "reason" in op


def test_settling_bad_arguments():
    for kw in ({"bound": 0.0}, {"t_max": -1.0}, {"interval": 0.0}, {"window": -1.0}):
        with pytest.raises(ValueError, match="settling"):
            Settling(**kw)
