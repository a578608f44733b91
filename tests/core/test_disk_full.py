"""A full disk loses nothing that was written and leaves nothing truncated (issue #20 sec. 4).

Every case writes into a 1 MiB tmpfs (``mount -t tmpfs``: needs root, which CI has) filled
to the brim, and checks: one line naming the file, the earlier content kept, no temporary
files left, and nothing half-written under the final name.
"""

import json
import os
import subprocess
import uuid

import numpy as np
import pytest

from powerassist.core.atomic import AtomicWriteError, atomic_write_bytes, atomic_write_text
from powerassist.core.logs import McapLog, partial_path
from powerassist.core.results import Results

pytestmark = pytest.mark.skipif(
    os.geteuid() != 0, reason="mounting a tmpfs needs root (CI is root)"
)


@pytest.fixture
def small_disk(tmp_path):
    d = tmp_path / f"tmpfs-{uuid.uuid4().hex[:8]}"
    d.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(d)], check=True)
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], check=False)


def _one_line_naming(err, path):
    msg = str(err)
    assert "\n" not in msg and str(path) in msg and "No space left on device" in msg, msg


def test_atomic_write_keeps_the_old_content_and_leaves_no_temp(small_disk):
    p = small_disk / "results.json"
    atomic_write_text(p, '{"old": 1}\n')
    with pytest.raises(AtomicWriteError) as e:
        atomic_write_bytes(p, b"x" * (2 << 20))  # 2 MiB into 1 MiB
    _one_line_naming(e.value, p)
    assert p.read_text() == '{"old": 1}\n'
    assert sorted(os.listdir(small_disk)) == ["results.json"]


def test_results_json_is_written_before_the_series(small_disk):
    res = Results(
        "s",
        "a study",
        metrics={"m": 1.5},
        series={"big": {"t_s": np.linspace(0, 1, 60_000), "x_m": np.zeros(60_000)}},
    )
    with pytest.raises(AtomicWriteError) as e:
        res.save(small_disk / "s")
    _one_line_naming(e.value, small_disk / "s" / "series_big.csv")
    # the numbers are kept whole; the CSV that did not fit is absent, not truncated
    assert json.loads((small_disk / "s" / "results.json").read_text())["metrics"] == {"m": 1.5}
    assert sorted(os.listdir(small_disk / "s")) == ["results.json"]


def test_mcap_on_a_full_disk_stays_partial_and_names_the_file(small_disk):
    path = small_disk / "runs.mcap"
    with pytest.raises(AtomicWriteError) as e:
        with McapLog(path, chunk_bytes=4096) as log:
            log.begin_run("r")
            log.channel("/sig", ("x",))
            for k in range(200_000):
                log.write("/sig", k * 1e-3, [float(k)])
    _one_line_naming(e.value, partial_path(path))
    assert not path.exists()  # nothing truncated under the finished name


def test_sweep_store_on_a_full_disk_is_one_line(small_disk):
    from powerassist.core.sweep import run_sweep

    store = small_disk / "sweep.jsonl"
    fd = os.open(small_disk / "filler", os.O_WRONLY | os.O_CREAT)
    try:  # fill the disk: not even the first record fits
        while os.write(fd, b"\0" * 4096):
            pass
    except OSError:
        pass
    finally:
        os.close(fd)
    with pytest.raises(OSError) as e:
        run_sweep(_big, {f"c{i}": i for i in range(50)}, store=store, executor=_Serial())
    _one_line_naming(e.value, store)


def _big(i):
    return {"case": i, "values": list(range(200))}


class _Serial:
    """A one-process executor (no pool to fork on a shared CI machine)."""

    def __new__(cls):
        from concurrent.futures import ThreadPoolExecutor

        return ThreadPoolExecutor(max_workers=1)


def test_a_figure_on_a_full_disk_leaves_no_truncated_png(small_disk):
    from powerassist.core.plotting import pyplot, save

    plt = pyplot()
    (small_disk / "keep.txt").write_text("kept\n")
    fd = os.open(small_disk / "filler", os.O_WRONLY | os.O_CREAT)
    try:  # leave less room than one PNG of this figure needs
        while os.fstatvfs(fd).f_bavail * os.fstatvfs(fd).f_frsize > 8192:
            os.write(fd, b"\0" * 4096)
    finally:
        os.close(fd)
    fig, ax = plt.subplots(figsize=(8, 6))
    rng = np.random.default_rng(0)
    ax.imshow(rng.random((300, 400)))  # noise: the PNG does not compress below ~100 kB
    with pytest.raises(AtomicWriteError) as e:
        save(fig, small_disk, "fig.png")
    _one_line_naming(e.value, small_disk / "fig.png")
    assert sorted(os.listdir(small_disk)) == ["filler", "keep.txt"]


def test_analyze_fspac_on_a_full_disk_keeps_margins_json(small_disk):
    # the numbers first: margins.json is written before the figures, which then fill the disk
    from powerassist.analysis.fspac_analysis import analyze, write_analysis

    res = analyze("low", n_velocities=3, validate=False)
    out = small_disk / "a"
    fd = os.open(small_disk / "filler", os.O_WRONLY | os.O_CREAT)
    try:  # room for margins.json (~7 kB), not for the figures (~60 kB a PNG)
        while os.fstatvfs(fd).f_bavail * os.fstatvfs(fd).f_frsize > 24576:
            os.write(fd, b"\0" * 4096)
    finally:
        os.close(fd)
    with pytest.raises(AtomicWriteError) as e:
        write_analysis(res, out)
    msg = str(e.value)
    assert "\n" not in msg and str(out) in msg and "No space left on device" in msg, msg
    m = json.loads((out / "margins.json").read_text())
    assert m["apparatus"] == "low" and len(m["k_max"]) == len(res.velocities)
    for f in os.listdir(out):  # what is there is whole: no temporary or truncated file
        assert f in {"margins.json"} or f.split(".")[-1] in {"png", "csv", "json"}, f
        if f.endswith(".png"):
            assert (out / f).read_bytes().endswith(b"IEND\xaeB`\x82"), f
