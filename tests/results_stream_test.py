"""Streamed results of ``cosim run``: a killed run keeps what it had computed (issue 9 item 5).

Oracles: the CSV written in blocks during the run is, line for line, the file ``Result.write``
writes at the end; a real SIGKILL of a ``python -m cosim run`` subprocess leaves a CSV that parses
up to its last complete line and a summary.json that says ``"running"``.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cosim.results import Channel, Recorder

ROOT = Path(__file__).resolve().parents[1]


def test_recorder_stream_blocks_equal_the_final_file(tmp_path):
    rec = Recorder([Channel("a", ["a1", "a2"], ["m", "m"]), Channel("b", ["b"], [""])], 10)
    rec.open_stream(tmp_path / "s.csv")
    rng = np.random.default_rng(0)
    for i in range(7):
        rec.row(0.1 * i)[1:] = rng.normal(size=3) * 10.0 ** rng.integers(-8, 8)
        if i in (2, 3, 5):
            rec.flush()
            lines = (tmp_path / "s.csv").read_text().splitlines()
            assert len(lines) == 1 + rec.n  # header + every row so far, nothing half written
    rec.close_stream()
    np.savetxt(tmp_path / "ref.csv", rec.data[:rec.n], delimiter=",", header=",".join(rec.header()), comments="",
               fmt="%.10g")
    assert (tmp_path / "s.csv").read_text() == (tmp_path / "ref.csv").read_text()


def test_finished_run_rewrites_running_files(tmp_path):
    from cosim.master import run_scenario

    res = run_scenario("object-push", tmp_path, t_end=0.05, plots=False)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["status"] == "ok" and s["t_reached"] == pytest.approx(0.05)
    data = np.loadtxt(tmp_path / "timeseries.csv", delimiter=",", skiprows=1, ndmin=2)
    np.testing.assert_allclose(data[:, 0], res.time, rtol=1e-9, atol=1e-12)  # %.10g
    assert not list(tmp_path.glob("*.tmp"))


def test_sigkill_leaves_readable_files(tmp_path):
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    cmd = [sys.executable, "-m", "cosim", "run", "paper-position-only", "--out", str(out), "--quiet", "--no-plots"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path)
    csv = out / "timeseries.csv"
    try:
        deadline = time.monotonic() + 300
        # wait for the first streamed block (FMU build and imports may take a while), then let it run
        while time.monotonic() < deadline and proc.poll() is None:
            if csv.is_file() and len(csv.read_text().splitlines()) > 2:
                break
            time.sleep(0.2)
        assert proc.poll() is None, f"cosim run ended early: {proc.communicate()[1].decode()[-2000:]}"
        s0 = json.loads((out / "summary.json").read_text())
        assert s0["status"] == "running" and s0["scenario"] == "paper-position-only"
        time.sleep(2.5)
        n_before = len(csv.read_text().splitlines())
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    text = csv.read_text()
    lines = text.splitlines()
    assert len(lines) >= n_before > 2  # the file kept growing while the run went (flushes every 0.5 s)
    header = lines[0].split(",")
    complete = lines[1:] if text.endswith("\n") else lines[1:-1]
    data = np.array([[float(x) for x in ln.split(",")] for ln in complete])
    assert data.shape[1] == len(header) and header[0] == "t [s]"
    t = data[:, 0]
    assert t[0] == 0.0 and np.all(np.diff(t) > 0) and t[-1] < 20.0
    np.testing.assert_allclose(np.diff(t), 0.005, rtol=1e-9)  # every record instant, none lost in between
    assert np.all(np.isfinite(data))
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "running" and s["failure"] is None
    assert 0.0 < s["t_reached"] <= t[-1] + 1e-12  # the summary names a time the CSV holds
