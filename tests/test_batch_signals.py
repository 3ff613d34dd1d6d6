"""batch under Ctrl-C, SIGTERM and SIGKILL: it stops promptly, keeps what finished, leaves no worker
behind, and --resume goes on; a resumed run redoes whatever was made with other settings."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers import batch_command

SLOW = "cmu_bvh__SheffieldML_GPmat/10_01.bvh"  # optimal at 20% takes a second or more per copy
PROMPT = 20.0  # seconds: generous on a loaded machine; before the fix the pool ran on for about a minute


def _copies(data: Path, tmp_path: Path, n: int) -> Path:
    src = tmp_path / "in"
    src.mkdir()
    payload = (data / SLOW).read_bytes()
    for i in range(n):
        (src / f"c{i:02d}.bvh").write_bytes(payload)
    return src


def _start(src: Path, out: Path, *extra: str) -> subprocess.Popen:
    cmd = batch_command(src, out, "--method", "optimal", "--ratio", "0.2", "--workers", "2", *extra)
    return subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )


def _wait_for_first_output(proc: subprocess.Popen, out: Path) -> None:
    deadline = time.time() + 120
    while time.time() < deadline and not list(out.glob("*.keys.json")):
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.01)
    assert list(out.glob("*.keys.json")), "no file finished in time"


def _children(pid: int) -> set[int]:
    kids = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        kids |= {int(k) for k in (task / "children").read_text().split()}
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


def _wait_gone(pids: set[int], seconds: float) -> set[int]:
    deadline = time.time() + seconds
    while time.time() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.05)
    return {p for p in pids if _alive(p)}


def _summary_paths(out: Path) -> list[str]:
    with (out / "summary.csv").open(newline="") as fh:
        return sorted(Path(r["path"]).name for r in csv.DictReader(fh))


@pytest.mark.parametrize(
    "how", ["sigint-group", "sigint-twice", "sigterm-parent"], ids=["ctrl-c", "ctrl-c-twice", "sigterm"]
)
def test_an_interrupted_batch_stops_promptly_keeps_finished_rows_and_resumes(data, tmp_path, how):
    src, out = _copies(data, tmp_path, 24), tmp_path / "out"
    proc = _start(src, out)
    _wait_for_first_output(proc, out)
    workers = _children(proc.pid)
    assert workers, "the pool has worker processes"
    start = time.time()
    if how == "sigterm-parent":
        proc.send_signal(signal.SIGTERM)
    else:
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal sends: the parent and every worker
        if how == "sigint-twice":
            time.sleep(0.3)
            os.killpg(proc.pid, signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=PROMPT)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail(f"batch still running {PROMPT:g} s after the signal")
    assert proc.returncode == 130, err
    assert time.time() - start < PROMPT
    assert "--resume" in err and "Traceback" not in err
    assert not _wait_gone(workers, 5.0), "workers outlived the batch"
    finished = sorted(p.name[: -len(".keys.json")] for p in out.glob("*.keys.json"))
    assert 1 <= len(finished) < 24
    assert _summary_paths(out) == finished  # every finished file has its row, and only those
    assert not list(out.glob(".*.tmp"))
    r = subprocess.run(
        [sys.executable, "-m", "keyposer.cli", "batch", str(src), "-o", str(out)]
        + ["--method", "optimal", "--ratio", "0.2", "--workers", "2", "--resume"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert f"({len(finished)} up to date, not redone)" in r.stdout
    assert len(_summary_paths(out)) == 24


def test_workers_die_with_a_killed_batch(data, tmp_path):
    src, out = _copies(data, tmp_path, 12), tmp_path / "out"
    proc = _start(src, out)
    _wait_for_first_output(proc, out)
    workers = _children(proc.pid)
    assert workers
    proc.send_signal(signal.SIGKILL)
    proc.communicate()
    assert not _wait_gone(workers, 10.0), "workers outlived a SIGKILLed batch"


def test_resume_redoes_files_made_with_other_settings(data, tmp_path):
    src = tmp_path / "in"
    src.mkdir()
    (src / "walk.bvh").write_bytes((data / "peer_tests__OlafHaag_bvh-toolbox/walk01.bvh").read_bytes())
    out = tmp_path / "out"

    def batch(*args: str) -> subprocess.CompletedProcess:
        cmd = batch_command(src, out, "--workers", "1", *args)
        return subprocess.run(cmd, capture_output=True, text=True)

    def keys() -> int:
        return len(json.loads((out / "walk.bvh.keys.json").read_text())["keyframes"])

    assert batch("--count", "5").returncode == 0 and keys() == 5
    r = batch("--count", "5", "--resume")
    assert "(1 up to date, not redone)" in r.stdout
    for changed in (
        ["--count", "50"],
        ["--ratio", "0.1"],
        ["--method", "isodata"],
        ["--method", "isodata", "--set", "spread=axis"],
        ["--count", "5", "--fps", "60"],
    ):
        r = batch(*changed, "--resume")
        assert r.returncode == 0 and "up to date" not in r.stdout, (changed, r.stdout)
    assert batch("--count", "50", "--resume").returncode == 0 and keys() == 50
