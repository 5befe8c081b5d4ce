"""Fuzz: two plans into one ``--out`` and SIGTERM while writing (issue #16 items 1 and 2).

Real processes (``python -m geocage``), so these cost the imports: about
2.5 s each.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT, write_synthetic_survey


def _plan(config: Path, out: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "geocage", "plan", str(config), "--out", str(out), "-q"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def test_two_plans_into_one_out_one_wins_the_other_exits_2(tmp_path):
    config = write_synthetic_survey(tmp_path / "survey")
    parent = tmp_path / "runs"
    parent.mkdir()
    procs = [_plan(config, parent / "o") for _ in range(2)]
    results = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    codes = sorted(code for code, _ in results)
    assert codes == [0, 2], results
    loser = next(err for code, err in results if code == 2)
    assert "Traceback" not in loser and len(loser.strip().splitlines()) == 1 and "o" in loser
    assert sorted(p.name for p in parent.iterdir()) == ["o"]  # no temp folder left


def test_sigterm_while_writing_leaves_nothing_and_exits_143(tmp_path):
    config = write_synthetic_survey(tmp_path / "survey")
    parent = tmp_path / "runs"
    parent.mkdir()
    proc = _plan(config, parent / "o")
    deadline = time.monotonic() + 300

    def staging() -> bool:  # the lock beside --out is made at the start; the staging folder at the write
        return any(p.name.endswith(".tmp") for p in parent.iterdir())

    while proc.poll() is None and not staging() and time.monotonic() < deadline:
        time.sleep(0.005)  # until the write phase makes its staging folder
    if proc.poll() is not None:
        pytest.skip("the plan finished before its write phase could be caught")
    proc.send_signal(signal.SIGTERM)
    code = proc.wait(timeout=60)
    err = proc.stderr.read()
    assert code == 143, err
    assert "Traceback" not in err
    assert not any(parent.iterdir()), sorted(p.name for p in parent.iterdir())
