"""Resource faults and corrupt bags: a read-only or full output directory, an unwritable logs/,
and ``./atlas analyze`` on truncated or corrupt bags end with one line naming the path and the
cause, a non-zero exit and no traceback (issue 13 items 4 and 6).

Read-only and full filesystems are real ones: a tmpfs mounted (read-only, or small and filled)
inside a private mount namespace (``unshare -rm``), so nothing depends on file permissions,
which root ignores.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from atlas_sim.modes.composed import run_composed
from atlas_sim.run.scenario import load
from tests.helpers import ROOT, atlas

TERMINAL = os.path.join(ROOT, "scenarios", "terminal.yaml")
CLI = f"{shlex.quote(sys.executable)} -m atlas_sim.cli"


def _can_unshare() -> bool:
    if not shutil.which("unshare"):
        return False
    try:
        return subprocess.run(["unshare", "-rm", "true"], capture_output=True, timeout=10).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


needs_mounts = pytest.mark.skipif(not _can_unshare(), reason="needs unshare -rm (private mount namespace)")


def in_mount_namespace(script: str, timeout: float = 180) -> subprocess.CompletedProcess:
    """Run a shell script in a private mount namespace (its mounts vanish with it)."""
    return subprocess.run(
        ["unshare", "-rm", "sh", "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=timeout
    )


def assert_one_line_failure(r, *needles: str, code: int | None = 2) -> str:
    """A non-zero exit (``code`` if given), no traceback, and one stderr line with ``needles``."""
    assert r.returncode != 0, r.stdout + r.stderr
    if code is not None:
        assert r.returncode == code, r.stdout + r.stderr
    assert "Traceback" not in r.stdout + r.stderr, r.stderr
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, r.stderr
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def run_cmd(out: str, mode: str, *extra: str) -> str:
    return (
        f"{CLI} run {shlex.quote(TERMINAL)} --mode {mode} --out {shlex.quote(out)} --quiet "
        f"--set t_max_s=1 {' '.join(extra)}"
    )


# ------------------------------------------------------------------ the run directory
@needs_mounts
@pytest.mark.parametrize("mode", ["composed", "distributed"])
def test_out_on_a_read_only_filesystem(tmp_path, mode):
    mnt = tmp_path / "ro"
    mnt.mkdir()
    out = f"{mnt}/run"
    r = in_mount_namespace(f"mount -t tmpfs -o ro tmpfs {mnt} && {run_cmd(out, mode)}")
    assert_one_line_failure(r, out, "read-only file system")


@needs_mounts
def test_unwritable_log_directory(tmp_path):
    mnt = tmp_path / "disk"
    mnt.mkdir()
    out = f"{mnt}/run"
    r = in_mount_namespace(
        f"mount -t tmpfs -o size=256m tmpfs {mnt} && mkdir -p {out}/logs && "
        f"mount -t tmpfs -o ro tmpfs {out}/logs && {run_cmd(out, 'distributed')} ; "
        f"rc=$?; ls -A {out}/logs; exit $rc"
    )
    assert_one_line_failure(r, f"{out}/logs", "read-only file system")
    assert r.stdout.strip() == ""  # no node log: no process was started


@needs_mounts
@pytest.mark.parametrize("mode", ["composed", "distributed"])
def test_full_disk_at_the_start(tmp_path, mode):
    mnt = tmp_path / "full"
    mnt.mkdir()
    out = f"{mnt}/run"
    r = in_mount_namespace(
        f"mount -t tmpfs -o size=2m tmpfs {mnt} && "
        f"(dd if=/dev/zero of={mnt}/fill bs=64k 2>/dev/null; true) && {run_cmd(out, mode)}"
    )
    assert_one_line_failure(r, out, "no space left on device")


@needs_mounts
def test_too_little_space_at_the_start(tmp_path):
    # a filesystem with room for the write test but less than a run's floor of free space
    mnt = tmp_path / "small"
    mnt.mkdir()
    out = f"{mnt}/run"
    r = in_mount_namespace(f"mount -t tmpfs -o size=8m tmpfs {mnt} && {run_cmd(out, 'composed')}")
    assert_one_line_failure(r, out, "no space left on device", "MiB free")


def test_out_is_a_file(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    r = atlas(
        "run", TERMINAL, "--mode", "composed", "--out", str(f / "run"), "--quiet", "--set", "t_max_s=1", timeout=120
    )
    assert_one_line_failure(r, str(f / "run"), "cannot be created", "not a directory")


@needs_mounts
@pytest.mark.slow
def test_disk_filling_during_the_run_ends_without_traceback(tmp_path):
    # GIVEN a run directory on a 72 MiB filesystem that a writer fills shortly after the start
    mnt = tmp_path / "filling"
    mnt.mkdir()
    out = f"{mnt}/run"
    r = in_mount_namespace(
        f"mount -t tmpfs -o size=72m tmpfs {mnt} && "
        f"(sleep 0.3; dd if=/dev/zero of={mnt}/fill bs=1M 2>/dev/null) & "
        f"{CLI} run {shlex.quote(TERMINAL)} --mode composed --out {out} --quiet; rc=$?; wait; exit $rc"
    )
    # THEN the run fails naming the cause, without a traceback
    assert r.returncode != 0, r.stdout + r.stderr
    assert "Traceback" not in r.stdout + r.stderr, r.stderr
    assert "no space left on device" in (r.stdout + r.stderr).lower()


# ------------------------------------------------------------------ analyze on bad bags
@pytest.fixture(scope="module")
def good_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("good") / "run"
    s = run_composed(load(TERMINAL, sets={"t_max_s": 2.0}), str(out))
    assert s["outcome"] == "timeout"
    return out


def _copy(good_run, tmp_path) -> Path:
    dst = tmp_path / "run"
    shutil.copytree(good_run, dst)
    return dst


def _mcap(run: Path) -> Path:
    return next((run / "bag").glob("*.mcap"))


def _truncate(run):
    p = _mcap(run)
    os.truncate(p, p.stat().st_size // 2)


def _zero(run):
    os.truncate(_mcap(run), 0)


def _garbage(run):
    p = _mcap(run)
    data = bytearray(p.read_bytes())
    for i in range(200, len(data) - 200, 97):
        data[i] ^= 0x5A
    p.write_bytes(bytes(data))


def _no_mcap(run):
    _mcap(run).unlink()


def _bad_metadata(run):
    (run / "bag" / "metadata.yaml").write_text("rosbag2_bagfile_information: [unbalanced\n")


@pytest.mark.parametrize(
    "damage",
    [_truncate, _zero, _garbage, _no_mcap, _bad_metadata],
    ids=["truncated", "zero-bytes", "corrupt", "no-mcap", "bad-metadata"],
)
def test_analyze_a_damaged_bag_exits_2_in_one_line(good_run, tmp_path, damage):
    run = _copy(good_run, tmp_path)
    damage(run)
    r = atlas("analyze", str(run), "--no-plots", timeout=120)
    assert_one_line_failure(r, str(run / "bag"), "cannot read the bag")
    assert not (run / "analysis").exists()


def test_analyze_a_missing_bag(tmp_path):
    r = atlas("analyze", str(tmp_path / "nothing"), timeout=60)
    assert_one_line_failure(r, "no rosbag2 bag")


def test_analyze_the_intact_bag_still_works(good_run, tmp_path):
    run = _copy(good_run, tmp_path)
    r = atlas("analyze", str(run), "--no-plots", timeout=120)
    assert r.returncode == 0, r.stderr
    assert (run / "analysis" / "metrics.json").exists()


@needs_mounts
def test_analyze_into_a_read_only_directory(good_run, tmp_path):
    mnt = tmp_path / "ro"
    mnt.mkdir()
    r = in_mount_namespace(
        f"mount -t tmpfs -o ro tmpfs {mnt} && {CLI} analyze {good_run} --no-plots --out {mnt}/analysis"
    )
    assert_one_line_failure(r, f"{mnt}/analysis", "read-only file system")


def test_a_module_that_cannot_be_built_ends_in_one_line(tmp_path):
    # GIVEN params that no schema checks (a toy class without Params) and that its constructor refuses
    from tests.helpers import FALLING

    out = tmp_path / "run"
    r = atlas(
        "run",
        FALLING,
        "--mode",
        "composed",
        "--out",
        str(out),
        "--quiet",
        "--set",
        "modules.act.params.thrust_max_N=lots",
        timeout=120,
    )
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    lines = [l for l in r.stderr.splitlines() if l.strip() and not l.startswith("atlas: running")]
    assert len(lines) == 1 and "module act: could not be built" in lines[0] and "'lots'" in lines[0], r.stderr
