"""Command line and sweep with the real FMU and plant: a run, a diverging run, a 2-point sweep."""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.sweep import run_sweep

ROOT = Path(__file__).resolve().parents[1]


def cosim(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def test_cli_run_writes_results(tmp_path):
    r = cosim("run", "paper-position-only", "--out", str(tmp_path), "--t-end", "0.1", "--fmi", "2",
              "--set", "controller.kP=0.3")
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["status"] == "ok" and s["fmi_version"] == 2 and s["t_reached"] == 0.1
    assert "source" in s and "controller.kP" in s["source"]
    header = (tmp_path / "timeseries.csv").read_text().splitlines()[0]
    assert header.startswith("t [s],q1 [rad]")


def test_cli_divergence_exits_nonzero_and_keeps_results(tmp_path):
    # 5 ms is ten times the paper default: far outside the sampled-loop stability boundary
    r = cosim("run", "paper-position-only", "--out", str(tmp_path), "--macro-step", "0.005", "--t-end", "10", "--quiet")
    assert r.returncode == 2, r.stderr
    assert "t = " in r.stderr and ("diverged" in r.stderr or "failure" in r.stderr)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["status"] == "failed" and s["failure"] in r.stderr
    assert 0 < s["t_reached"] < 10
    # the example message of docs/cosim.md "Divergence"
    assert s["failure"] == "diverged at t = 0.0150 s: joint velocity |qd| = 37.8 rad/s exceeds qd_max = 20 rad/s"
    data = np.loadtxt(tmp_path / "timeseries.csv", delimiter=",", skiprows=1, ndmin=2)
    assert data[-1, 0] == s["t_reached"] and data.shape[0] >= 3
    assert (tmp_path / "joint_angles.png").is_file()
    # diverges = grows: |qd| rises by a factor > 2 per recorded step up to beyond qd_max (20 rad/s)
    header = (tmp_path / "timeseries.csv").read_text().splitlines()[0].split(",")
    qd = np.abs(data[:, [i for i, h in enumerate(header) if re.fullmatch(r"qd\d+", h.split(" ")[0])]]).max(axis=1)
    assert qd[-1] > 20.0 and np.all(qd[-2:] > 2.0 * qd[-3:-1])


def test_cli_interrupt_keeps_results(tmp_path):
    """Ctrl-C (SIGINT) during a long run: non-zero exit, the results so far are on disk."""
    import signal
    import threading
    import time

    # the child gets the default SIGINT disposition even if this test runs under a shell that
    # ignores SIGINT for background jobs (Python then never installs its Ctrl-C handler)
    p = subprocess.Popen([sys.executable, "-m", "cosim", "run", "paper-position-only", "--out", str(tmp_path)],
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    err: list[str] = []
    started = threading.Event()

    def read() -> None:  # the progress bar on stderr shows when the macro-step loop runs
        while ch := p.stderr.read(1):
            err.append(ch)
            if "step/s" in "".join(err[-200:]):
                started.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    assert started.wait(timeout=180), "".join(err)
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    p.wait(timeout=120)
    reader.join(timeout=30)
    text = "".join(err)
    assert p.returncode == 2, text
    assert "interrupted by the user at t = " in text
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["status"] == "failed" and s["failure"].startswith("interrupted by the user")
    assert 0 < s["t_reached"] < s["t_end"]
    data = np.loadtxt(tmp_path / "timeseries.csv", delimiter=",", skiprows=1, ndmin=2)
    assert data[-1, 0] == pytest.approx(s["t_reached"], abs=1e-9)  # the CSV holds 10 significant digits


def test_sweep_two_runs_on_dask(tmp_path):
    table = run_sweep("object-push", {"controller.kP": [0.2, 0.3]}, tmp_path,
                      overrides={"simulation.t_end": 0.05}, workers=2, scheduler="distributed")
    assert [row["controller.kP"] for row in table] == [0.2, 0.3]
    assert all(row["status"] == "ok" for row in table), table
    js = json.loads((tmp_path / "sweep.json").read_text())
    assert len(js["runs"]) == 2
    lines = (tmp_path / "sweep.csv").read_text().splitlines()
    assert len(lines) == 3 and lines[0].startswith("controller.kP,run_dir,status")
    for i in range(2):
        assert (tmp_path / f"run_{i}" / "summary.json").is_file()


def test_cli_sweep(tmp_path):
    r = cosim("sweep", "object-push", "--param", "simulation.macro_step=0.0005,0.00025", "--out", str(tmp_path),
              "--t-end", "0.02", "--scheduler", "processes")
    assert r.returncode == 0, r.stderr
    rows = json.loads((tmp_path / "sweep.json").read_text())["runs"]
    assert [row["simulation.macro_step"] for row in rows] == [0.0005, 0.00025]
    assert all(row["status"] == "ok" for row in rows)
