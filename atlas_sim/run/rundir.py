"""The run directory, checked before anything starts.

Purpose
    ``new_run_dir(out, name, mode)`` is the run directory of a new run, for the command line
    and the Python API alike: ``out``, or when none is given ``default_run_dir(name)``
    (``runs/<name>-<YYYYmmdd-HHMMSS>-<pid>-<n>``, under ``$ATLAS_RUNS_DIR`` when set), refused
    when it already holds a run (:class:`RunDirTaken`), then prepared.
    ``prepare(out, mode)`` creates the run directory (and ``logs/`` for the node logs of
    a distributed run), proves that each can be written, and that the filesystem holding
    them has at least ``MIN_FREE_BYTES`` free. A failure is a :class:`RunDirError` whose
    message is one line naming the path and the cause (read-only file system, permission
    denied, no space left on device, ...), so that the command line can refuse the run
    with a clear message and start no process.
Assumptions
    A write test (a small file, written, flushed to disk and removed) is what proves a
    directory writable: permission bits say nothing for root or on a read-only mount.
Limitations
    The free-space figure is a floor taken at the start, not an estimate of the bag: a
    disk that fills during the run ends the run ``aborted`` (the recorder's concern).
"""

from __future__ import annotations

import errno
import itertools
import os
import time

#: smallest free space on the run directory's filesystem at the start of a run [bytes]
MIN_FREE_BYTES = 64 << 20
_PROBE_BYTES = 64 << 10


class RunDirError(Exception):
    """The run directory cannot hold a run; the message names the path and the cause."""


class RunDirTaken(RunDirError):
    """The run directory already holds a run (``<out> already holds a run``)."""


def os_cause(exc: OSError) -> str:
    """The cause of an OSError in words (``read-only file system``, ``no space left on device``)."""
    cause = exc.strerror or (errno.errorcode.get(exc.errno, "") if exc.errno else "") or str(exc)
    return cause[:1].lower() + cause[1:]


def describe_os_error(exc: OSError, path: str | None = None) -> str:
    """``PATH: cause`` of an OSError in one line (e.g. ``/x/bag: no space left on device``)."""
    return f"{exc.filename or path or '?'}: {os_cause(exc)}"


def _probe(directory: str, what: str) -> None:
    probe = os.path.join(directory, f".atlas-write-test-{os.getpid()}")
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        try:
            os.write(fd, b"\0" * _PROBE_BYTES)
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError as exc:
        raise RunDirError(f"{what} {directory} is not writable: {os_cause(exc)}") from exc
    finally:
        try:
            os.unlink(probe)
        except OSError:
            pass


def _mkdir(directory: str, what: str) -> None:
    try:
        os.makedirs(directory, exist_ok=True)
    except OSError as exc:
        raise RunDirError(f"{what} {directory} cannot be created: {os_cause(exc)}") from exc
    if not os.path.isdir(directory):
        raise RunDirError(f"{what} {directory} is not a directory")


def free_bytes(directory: str) -> int:
    """Bytes available to this user on the filesystem of ``directory``."""
    st = os.statvfs(directory)
    return st.f_bavail * st.f_frsize


def prepare(out: str, mode: str = "composed", min_free_bytes: int = MIN_FREE_BYTES) -> str:
    """Create and check the run directory ``out``; return its absolute path.

    Parameters
    ----------
    out : str
        The run directory (created with its parents).
    mode : str
        ``"distributed"`` (or any mode that starts node processes) also prepares ``logs/``.
    min_free_bytes : int
        Free space required on the filesystem of ``out``.

    Raises
    ------
    RunDirError
        One line naming the path and the cause.
    """
    out = os.path.abspath(out)
    _mkdir(out, "run directory")
    _probe(out, "run directory")
    if mode != "composed":
        logs = os.path.join(out, "logs")
        _mkdir(logs, "log directory")
        _probe(logs, "log directory")
    free = free_bytes(out)
    if free < min_free_bytes:
        raise RunDirError(
            f"run directory {out}: no space left on device ({free >> 20} MiB free, a run needs at "
            f"least {min_free_bytes >> 20} MiB)"
        )
    return out


#: the project's folder of runs, where a run without ``out`` goes unless $ATLAS_RUNS_DIR is set
RUNS_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "runs")
_SERIAL = itertools.count()


def default_run_dir(name: str) -> str:
    """``<runs>/<name>-<YYYYmmdd-HHMMSS>-<pid>-<n>``: the run directory of a run named ``name``
    when none is given. ``<runs>`` is ``$ATLAS_RUNS_DIR`` when set, else the project's ``runs/``;
    ``n`` counts the directories named so in this process (0 first), so that two runs started
    in the same second by one script never share one."""
    base = os.environ.get("ATLAS_RUNS_DIR") or RUNS_DIR
    return os.path.join(base, f"{name}-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}-{next(_SERIAL)}")


def new_run_dir(out: str | None, name: str, mode: str) -> str:
    """The prepared run directory of a new run of scenario ``name`` in ``mode``; its absolute path.

    ``out`` (else :func:`default_run_dir`) must not hold a run (a ``bag/``): :class:`RunDirTaken`;
    then :func:`prepare` checks it (:class:`RunDirError`).
    """
    out = out or default_run_dir(name)
    if os.path.exists(os.path.join(out, "bag")):
        raise RunDirTaken(f"{out} already holds a run")
    return prepare(out, mode)


SCENARIO_FILE = "scenario.yaml"
PARAMS_FILE = "params.yaml"


def write_records(scen, out: str) -> str:
    """Write ``scenario.yaml``, ``params.yaml`` and ``vehicle_data.json`` of ``scen`` into the
    run directory ``out``; return the path of ``scenario.yaml`` (what nodes are started with)."""
    from atlas_sim.run import icd
    from atlas_sim.run.scenario import canonical_yaml, params_yaml

    os.makedirs(out, exist_ok=True)
    for name, text in ((SCENARIO_FILE, canonical_yaml(scen)), (PARAMS_FILE, params_yaml(scen))):
        with open(os.path.join(out, name), "w") as fh:
            fh.write(text)
    icd.write_vehicle_data(scen, out)
    return os.path.join(out, SCENARIO_FILE)
