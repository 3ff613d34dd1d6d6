"""Batch runs over the shared data: engines agree, faults are isolated, resume works."""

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

from corpus import NO_SKELETON
from helpers import batch_command
from keyposer import Request
from keyposer.batch import BatchError, process_file, run_batch
from keyposer.summary import COLUMNS, TIMING_COLUMNS


def read_summary(out: Path) -> list[dict[str, str]]:
    with (out / "summary.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


def output_files(out: Path) -> dict[str, bytes]:
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.rglob("*.json"))}


@pytest.fixture(scope="module")
def corpus_runs(data, tmp_path_factory):
    """The whole shared corpus with 1 worker, 2 workers and a local Dask cluster."""
    runs = {}
    for name, kw in (
        ("w1", {"workers": 1}),
        ("w2", {"workers": 2}),
        ("dask", {"dask": "local", "workers": 2}),
    ):
        out = tmp_path_factory.mktemp(name)
        res = run_batch([data], out, Request("isodata"), **kw)
        runs[name] = (out, res)
    return runs


@pytest.mark.corpus
def test_one_row_per_motion_file_in_input_order(data, corpus_runs):
    out, res = corpus_runs["w1"]
    rows = read_summary(out)
    motion_files = sorted(p for p in data.rglob("*") if p.suffix.lower() in (".bvh", ".amc", ".c3d"))
    assert [r["path"] for r in rows] == [str(p) for p in motion_files]
    assert list(rows[0]) == [c for c in COLUMNS if c not in TIMING_COLUMNS]
    by_path = {r["path"]: r for r in rows}
    for rel in NO_SKELETON:
        r = by_path[str(data / rel)]
        assert (
            r["status"] == "failed"
            and r["error"].startswith("no skeleton found")
            and r["path"] not in r["error"]
        )
    ok = [r for r in rows if r["status"] == "ok"]
    assert len(ok) >= 50 and all(int(r["key_count"]) == len(r["keyframes"].split()) for r in ok)
    assert res.failed == len(rows) - len(ok)


@pytest.mark.corpus
def test_engines_and_worker_counts_give_identical_results(corpus_runs):
    (o1, _), (o2, _), (od, _) = corpus_runs["w1"], corpus_runs["w2"], corpus_runs["dask"]
    assert read_summary(o1) == read_summary(o2) == read_summary(od)
    assert output_files(o1) == output_files(o2) == output_files(od)


def _small_corpus(data, tmp_path) -> Path:
    src = tmp_path / "in"
    src.mkdir()
    for rel in (
        "cmu_asfamc__Visdoom_mocapPlayer/07-walk.asf",
        "cmu_asfamc__Visdoom_mocapPlayer/07_01-walk.amc",
        "cmu_asfamc__Visdoom_mocapPlayer/07_05-walk.amc",
        "cmu_asfamc__Visdoom_mocapPlayer/07_12-walk.amc",
        "peer_tests__OlafHaag_bvh-toolbox/walk01.bvh",
        "cmu_bvh__SheffieldML_GPmat/10_01.bvh",
        "cmu_bvh__SheffieldML_GPmat/11_01.bvh",
        "cmu_bvh__yuki-koyama_bvh11/131_01.bvh",
        "cmu_bvh__yuki-koyama_bvh11/131_02.bvh",
    ):
        (src / Path(rel).name).write_bytes((data / rel).read_bytes())
    return src


def test_killed_batch_resumes_to_the_same_summary(data, tmp_path):
    src = _small_corpus(data, tmp_path)
    reference = tmp_path / "reference"
    run_batch([src], reference, Request("optimal", ratio=0.05), workers=1)
    out = tmp_path / "out"
    cmd = batch_command(src, out, "--method", "optimal", "--ratio", "0.05", "--workers", "1")
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    # Kill it as soon as the first file is written (polling every 2 ms): the
    # other seven take far longer than that, so the kill lands mid-batch.
    deadline = time.time() + 120
    while time.time() < deadline and not list(out.glob("*.keys.json")):
        time.sleep(0.002)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    finished = {p.name: p.stat().st_mtime_ns for p in out.glob("*.keys.json")}
    assert 1 <= len(finished) < 8, finished
    for p in out.glob("*.keys.json"):  # whatever exists is complete: writes are atomic
        json.loads(p.read_text())
    # A SIGKILL mid-write can leave the writer's temporary file; the resumed run removes it.
    unfinished = sorted(
        {p.name for p in src.iterdir() if p.suffix != ".asf"} - {n[: -len(".keys.json")] for n in finished}
    )
    stale = out / f".{unfinished[0]}.keys.json.k1ll3d.tmp"
    stale.write_text("{half a fi")
    r = subprocess.run([*cmd, "--resume"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert f"({len(finished)} up to date, not redone)" in r.stdout
    assert not stale.exists() and not list(out.glob(".*.tmp"))
    assert read_summary(out) == read_summary(reference)
    for name, mtime in finished.items():
        assert (out / name).stat().st_mtime_ns == mtime, f"{name} was redone"


CRASH_MARK = "KEYPOSER_TEST_CRASH_DIR"


def crashing_task(task):
    """A worker that dies (os._exit) on 10_01.bvh: always, or once when a marker file says so."""
    if task.path.endswith("10_01.bvh"):
        marker = Path(os.environ[CRASH_MARK]) / "crashed-once"
        if os.environ.get("KEYPOSER_TEST_CRASH_ALWAYS") or not marker.exists():
            marker.touch()
            os._exit(1)
    return process_file(task)


@pytest.mark.parametrize("always", [False, True])
def test_a_worker_killed_mid_file_leaves_no_partial_output(data, tmp_path, monkeypatch, always):
    import keyposer.batch as batch

    pools = []

    class CountedPool(batch.ProcessPoolExecutor):
        def __init__(self, *args, **kwargs):
            pools.append(kwargs.get("max_workers"))
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(batch, "ProcessPoolExecutor", CountedPool)
    src = _small_corpus(data, tmp_path)
    monkeypatch.setenv(CRASH_MARK, str(tmp_path))
    if always:
        monkeypatch.setenv("KEYPOSER_TEST_CRASH_ALWAYS", "1")
    out = tmp_path / "out"
    res = run_batch([src], out, Request("uniform", ratio=0.05), workers=2, _task_fn=crashing_task)
    # Only the tasks running at the crash (one per worker) are retried alone; the rest
    # share one fresh two-worker pool: not a pool per unfinished file.
    assert len(pools) <= 4 and pools.count(1) <= 2, pools
    rows = {Path(r["path"]).name: r for r in res.rows}
    assert len(rows) == 8  # every motion file has its row (the ASF is a skeleton)
    crashed = rows["10_01.bvh"]
    if always:
        assert crashed["status"] == "failed" and "worker process died" in crashed["error"]
        assert not (out / "10_01.bvh.keys.json").exists()
    else:  # retried on a fresh pool, and done
        assert (
            crashed["status"] == "ok" and json.loads((out / "10_01.bvh.keys.json").read_text())["keyframes"]
        )
    assert all(r["status"] == "ok" for name, r in rows.items() if name != "10_01.bvh")
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]


def test_a_pool_that_breaks_while_tasks_are_submitted_still_finishes_them(data, tmp_path, monkeypatch):
    """A worker can die before the parent has submitted every task (CI saw it: the
    crashing file is the largest, so it goes first); the later submits then raise
    BrokenProcessPool. Here the third submit raises, as a broken pool's would."""
    import keyposer.batch as batch

    class BreaksOnThirdSubmit(batch.ProcessPoolExecutor):
        calls = 0

        def submit(self, fn, /, *args, **kwargs):
            type(self).calls += 1
            if type(self).calls == 3:
                raise batch.BrokenProcessPool("a child process terminated abruptly")
            return super().submit(fn, *args, **kwargs)

    monkeypatch.setattr(batch, "ProcessPoolExecutor", BreaksOnThirdSubmit)
    src = _small_corpus(data, tmp_path)
    res = run_batch([src], tmp_path / "out", Request("uniform", ratio=0.05), workers=2)
    assert len(res.rows) == 8 and all(r["status"] == "ok" for r in res.rows)
    assert BreaksOnThirdSubmit.calls > 8  # the unsubmitted tasks were run again, one pool each


def test_outputs_stay_inside_outdir(data, tmp_path):
    src = _small_corpus(data, tmp_path)
    link = tmp_path / "elsewhere"
    link.symlink_to(src)
    out = tmp_path / "out"
    weird = [str(src / ".." / "in" / "walk01.bvh"), str(link / "11_01.bvh")]
    res = run_batch(weird, out, Request("uniform", ratio=0.1), workers=1)
    assert [r["status"] for r in res.rows] == ["ok", "ok"]
    for p in out.rglob("*"):
        assert p.resolve().is_relative_to(out.resolve())
    assert (src / "walk01.bvh").read_bytes() == (
        data / "peer_tests__OlafHaag_bvh-toolbox/walk01.bvh"
    ).read_bytes()


def test_bad_arguments_exit_2(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "keyposer.cli",
            "batch",
            str(tmp_path / "nothing*.bvh"),
            "-o",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "no such file" in r.stderr and "Traceback" not in r.stderr


def test_a_terminated_worker_removes_the_file_it_was_writing(tmp_path):
    """The pool terminates (SIGTERM) its other workers when one dies: they leave no temporary file."""
    import multiprocessing

    from keyposer import batch
    from keyposer.io import atomic

    tmp = tmp_path / ".x.keys.json.abcd.tmp"

    def child():
        batch._init_worker()
        tmp.write_text("half")
        atomic._in_progress.add(str(tmp))  # as atomic_write_bytes does while it writes
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(10)  # not reached: the handler exits

    proc = multiprocessing.get_context("fork").Process(target=child)
    proc.start()
    proc.join(30)
    assert proc.exitcode == 128 + signal.SIGTERM
    assert not tmp.exists()


def _listening_ports() -> set[int]:
    ports = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            if state == "0A":  # LISTEN
                ports.add(int(local.rsplit(":", 1)[1], 16))
    return ports


def test_the_local_dask_cluster_is_private():
    """TLS with a temporary certificate: a client without it cannot connect; no dashboard on 8787.
    (The refused clients talk to the scheduler through ``distributed.comm``: a refused ``Client``
    starts an event-loop thread of its own, which under load once failed to start within
    distributed's 10 s: an AssertionError of distributed's, not the refusal.)"""
    import asyncio
    import ssl

    from distributed.comm import connect

    from keyposer.batch import _private_local_cluster

    def handshake(address: str, context: ssl.SSLContext | None = None) -> None:
        async def talk() -> None:
            comm = await connect(address, timeout="3s", **({"ssl_context": context} if context else {}))
            await comm.write({"op": "identity"})
            await comm.read()

        asyncio.run(talk())

    before = _listening_ports()
    client, cluster = _private_local_cluster(1)
    try:
        assert cluster.scheduler_address.startswith("tls://127.0.0.1:")
        assert client.submit(sum, [1, 2]).result() == 3
        assert 8787 not in _listening_ports() - before
        anyone = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)  # TLS, but no client certificate
        anyone.check_hostname, anyone.verify_mode = False, ssl.CERT_NONE
        with pytest.raises(OSError):  # the scheduler closes it: "certificate required", or EOF
            handshake(cluster.scheduler_address, anyone)
        with pytest.raises(OSError):  # no TLS at all
            handshake(cluster.scheduler_address.replace("tls://", "tcp://"))
    finally:
        client.close()
        cluster.close()


def test_an_output_folder_inside_the_inputs_is_not_read_back(data, tmp_path):
    """--reduce writes BVH into OUTDIR; with OUTDIR inside the input folder, reruns and --resume work."""
    src = tmp_path / "in"
    src.mkdir()
    (src / "walk.bvh").write_bytes((data / "peer_tests__OlafHaag_bvh-toolbox/walk01.bvh").read_bytes())
    out = src / "out"
    for extra in ([], ["--resume"], []):
        r = subprocess.run(batch_command(src, out, "--count", "6", "--reduce", "--workers", "1", *extra),
                           capture_output=True, text=True)  # fmt: skip
        assert r.returncode == 0, r.stderr
        assert r.stdout.startswith("1 of 1 files")
    assert (out / "walk.bvh.keys.bvh").is_file()


def test_output_names_do_not_depend_on_the_other_inputs(data, tmp_path):
    a, b = tmp_path / "a" / "deep", tmp_path / "b"
    a.mkdir(parents=True)
    b.mkdir()
    walk = (data / "peer_tests__OlafHaag_bvh-toolbox/walk01.bvh").read_bytes()
    (a / "one.bvh").write_bytes(walk)
    (b / "two.bvh").write_bytes(walk)
    alone = run_batch([a], tmp_path / "o1", Request("uniform", count=4), workers=1)
    both = run_batch([a, b], tmp_path / "o2", Request("uniform", count=4), workers=1)
    assert [t.name for t in (tmp_path / "o1").glob("*.keys.json")] == ["one.bvh.keys.json"]
    assert sorted(t.name for t in (tmp_path / "o2").glob("*.keys.json")) == [
        "one.bvh.keys.json",
        "two.bvh.keys.json",
    ]
    assert len(alone.rows) == 1 and len(both.rows) == 2
    (b / "one.bvh").write_bytes(walk)
    with pytest.raises(BatchError, match=r"would both write one\.bvh\.keys\.json"):
        run_batch([a, b], tmp_path / "o3", Request("uniform", count=4), workers=1)


def test_a_symlink_inside_outdir_that_leads_out_is_refused(data, tmp_path):
    src = _small_corpus(data, tmp_path)
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (out / "walk01.bvh.report").symlink_to(elsewhere)
    with pytest.raises(BatchError, match="leads outside the output folder"):
        run_batch([src / "walk01.bvh"], out, Request("uniform", count=4), report=True, workers=1)
    assert not list(elsewhere.iterdir())


def test_summary_cells_are_never_spreadsheet_formulas(data, tmp_path, monkeypatch):
    (tmp_path / "=HYPERLINK(1).bvh").write_bytes(
        (data / "peer_tests__OlafHaag_bvh-toolbox/walk01.bvh").read_bytes()
    )
    monkeypatch.chdir(tmp_path)
    run_batch(["=HYPERLINK(1).bvh"], Path("out"), Request("uniform", count=4), workers=1)
    rows = (tmp_path / "out" / "summary.csv").read_text().splitlines()
    assert rows[1].startswith("'=HYPERLINK(1).bvh,") and ",=" not in rows[1]
