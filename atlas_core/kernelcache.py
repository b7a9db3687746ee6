"""The kernel cache keyed on each kernel's own source and its callees', refreshed incrementally.

Purpose
    numba keys a cached kernel on the modification time of the file that defines it. A kernel
    that calls (or inlines) a kernel of another file is compiled into one object with it, and
    numba does not invalidate it when that other file changes: a stale caller would run the old
    callee. atlas therefore stamps every kernel itself:

        stamp(k) = sha256(source of k, values of the globals k reads, stamp(c) for every callee c)

    and gives numba that stamp in place of the file's (``KernelLocator``), with a file name that
    does not hold the line number, so that an edit shifts no other kernel out of the cache. An
    edit to one kernel invalidates exactly that kernel and its callers, transitively; a comment
    outside every kernel invalidates nothing.
Refresh
    ``scan()`` reads every kernel's cache index (the signatures it was compiled for and the stamp
    they were compiled under) and sorts the kernels into fresh, stale and never compiled.
    ``compile_stale()`` compiles the stale ones again for the signatures the index lists, callees
    before callers, over ``jobs`` processes (fork). ``atlas_sim.warmup`` calls both, and flies the
    warm-up runs only when a kernel was never compiled (a fresh clone, a new kernel).
Stamp table
    Computing a stamp reads the kernel's source (inspect.getsource), about a third of a second
    for the kernels a run loads. The warm-up saves every stamp in ``atlas-stamps.pkl`` in the
    cache folder, with the path, mtime and size of every Python file of the model packages;
    a process whose files are those takes its stamps from the table (``saved_stamps``), any
    other computes them from the sources.
Assumptions
    A kernel's callees are found statically: the globals its code names (across nested code
    objects), the attributes of atlas modules it names, its closure cells, and, for plain Python
    functions among them (the ``overload`` entries of ``atlas_core.frames``), the same again.
    This over-approximates the call graph, which only costs a needless recompile. Global values
    that numba freezes into a kernel (numbers, tuples, arrays) are part of the stamp.
Limitations
    Kernels defined inside a function (``<locals>`` in the qualified name: the overload
    implementations) keep numba's own file-stamped cache; they call only kernels of their own file.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import multiprocessing
import os
import pickle
import re
import sys
import types

import numba
import numpy as np
from numba.core import caching, config, event
from numba.core.registry import CPUDispatcher

PACKAGES = ("atlas_core", "atlas_dke", "atlas_sen", "atlas_act", "atlas_gnc", "atlas_io")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# every dispatcher made by atlas_core.jit.kernel, in definition order
KERNELS: list = []


def mark(fn) -> None:
    """Mark a Python function as an atlas kernel's, before numba makes its dispatcher and cache."""
    fn._atlas_kernel = True


def register(dispatcher) -> None:
    if isinstance(dispatcher, CPUDispatcher):  # not with NUMBA_DISABLE_JIT=1 (a plain function)
        KERNELS.append(dispatcher)


class CompileCounter(event.Listener):
    """Counts the numba compilations (cache misses) in this process, with their function names."""

    def __init__(self):
        self.names: list[str] = []

    def on_start(self, ev):
        pass

    def on_end(self, ev):
        d = ev.data or {}
        disp = d.get("dispatcher")
        self.names.append(getattr(getattr(disp, "py_func", None), "__qualname__", str(disp)))


def count_compilations() -> CompileCounter:
    """Start counting the compilations of this process; returns the counter (``.names``)."""
    c = CompileCounter()
    event.register("numba:compile", c)
    return c


_LIBS = tuple({os.path.realpath(p) + os.sep for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)})


def _project(obj) -> bool:
    """Code of the project (atlas, a test, a user's kernels), not of the interpreter or a library."""
    f = getattr(getattr(obj, "__code__", None), "co_filename", None) or getattr(obj, "__file__", None)
    return bool(f) and not os.path.realpath(f).startswith(_LIBS)


def _ours(py_func) -> bool:
    """A kernel of atlas_core.jit.kernel defined at module level: KernelLocator caches it."""
    return getattr(py_func, "_atlas_kernel", False) and "<locals>" not in py_func.__qualname__


# ---------------------------------------------------------------------- stamps
_STAMPS: dict = {}
_BUSY: set = set()
_NAMED: dict = {}  # name_of_fn -> stamp of every stamp computed in this process
_SAVED: dict | None = None  # the stamp table of the last warm-up, if its sources are these
STAMP_TABLE = "atlas-stamps.pkl"


def _code_names(code) -> set:
    names = set(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            names |= _code_names(c)
    return names


def references(fn):
    """(name, value) of every global, atlas-module attribute and closure cell that ``fn`` names."""
    code = fn.__code__
    names = _code_names(code)
    g = getattr(fn, "__globals__", {})
    for n in sorted(names):
        if n not in g:
            continue
        v = g[n]
        yield n, v
        if isinstance(v, types.ModuleType) and _project(v):
            for a in sorted(names):
                if a != n and hasattr(v, a):
                    yield f"{n}.{a}", getattr(v, a)
    for var, cell in zip(code.co_freevars, fn.__closure__ or ()):
        try:
            yield var, cell.cell_contents
        except ValueError:  # an empty cell
            continue


def _value_text(v) -> str:
    """A text that changes when a value numba would freeze into a kernel changes."""
    if v is None or isinstance(v, (bool, int, float, complex, str, bytes)):
        return repr(v)
    if isinstance(v, (tuple, list)):
        return "(" + ",".join(_value_text(x) for x in v) + ")"
    if isinstance(v, np.ndarray):
        return f"ndarray{v.dtype.str}{v.shape}:" + hashlib.sha256(np.ascontiguousarray(v).tobytes()).hexdigest()
    if isinstance(v, (np.generic, np.dtype)):
        return repr(v)
    if isinstance(v, types.ModuleType):
        return "module " + v.__name__
    if isinstance(v, type):
        return "class " + v.__module__ + "." + v.__qualname__
    text = repr(v)
    # an object without a value repr (its address in it) stands for its type only
    return type(v).__qualname__ if " at 0x" in text else text


def _source(fn) -> str:
    try:
        return inspect.getsource(fn)
    except (OSError, TypeError):
        return fn.__code__.co_code.hex()


def sources_key() -> tuple:
    """(path, mtime [ns], size) of every Python file of the model packages: what the stamps are
    computed from (the globals a kernel reads are defined there too)."""
    out = []
    for pkg in PACKAGES:
        for d, subdirs, files in os.walk(os.path.join(ROOT, pkg)):
            subdirs[:] = sorted(x for x in subdirs if x != "__pycache__")
            for f in sorted(files):
                if f.endswith(".py"):
                    st = os.stat(os.path.join(d, f))
                    out.append((os.path.relpath(os.path.join(d, f), ROOT), st.st_mtime_ns, st.st_size))
    return tuple(out)


def _table_path() -> str:
    return os.path.join(config.CACHE_DIR or os.path.join(ROOT, ".numba-cache"), STAMP_TABLE)


def saved_stamps() -> dict:
    """The stamps the last warm-up saved ({name: stamp}), or {} when a source file changed since:
    a process that loads kernels then reads no kernel source (inspect.getsource of every kernel
    and callee was about a third of a second at each start)."""
    global _SAVED
    if _SAVED is None:
        _SAVED = {}
        try:
            with open(_table_path(), "rb") as fh:
                table = pickle.load(fh)
            if table.get("sources") == sources_key():
                _SAVED = table["stamps"]
        except (OSError, EOFError, pickle.UnpicklingError, AttributeError, TypeError, ValueError):
            pass
    return _SAVED


def save_stamps() -> int:
    """Write the stamps of every kernel (and of the functions they call) with the sources' key,
    for the next processes (``saved_stamps``); the number written. The warm-up calls it."""
    global _SAVED
    for d in KERNELS:
        stamp_of(d.py_func)
    key = sources_key()
    path = _table_path()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "wb") as fh:
        pickle.dump({"sources": key, "stamps": dict(_NAMED)}, fh)
    os.replace(tmp, path)
    _SAVED = dict(_NAMED)
    return len(_NAMED)


def stamp_of(fn) -> str:
    """The stamp of a kernel's Python function (or of a plain Python function a kernel calls)."""
    key = id(fn)
    if key in _STAMPS:
        return _STAMPS[key]
    fname = name_of_fn(fn)
    saved = saved_stamps().get(fname)
    if saved is not None:
        _STAMPS[key] = _NAMED[fname] = saved
        return saved
    if key in _BUSY:  # recursion: the cycle is covered by the outer stamp
        return "cycle " + fn.__qualname__
    _BUSY.add(key)
    try:
        h = hashlib.sha256(_source(fn).encode())
        for name, v in references(fn):
            if isinstance(v, CPUDispatcher):
                part = "kernel " + stamp_of(v.py_func)
            elif isinstance(v, types.FunctionType) and _project(v):
                part = "function " + stamp_of(v)
            elif isinstance(v, types.FunctionType):
                part = "function " + v.__module__ + "." + v.__qualname__
            else:
                part = _value_text(v)
            h.update(f"\0{name}\0{part}".encode())
        value = h.hexdigest()
    finally:
        _BUSY.discard(key)
    _STAMPS[key] = _NAMED[fname] = value
    return value


def callees(fn, seen=None) -> set:
    """Python functions of the kernels ``fn`` may call, through plain Python functions too."""
    seen = set() if seen is None else seen
    out = set()
    for _, v in references(fn):
        if isinstance(v, CPUDispatcher):
            out.add(v.py_func)
        elif isinstance(v, types.FunctionType) and _project(v) and id(v) not in seen:
            seen.add(id(v))
            out |= callees(v, seen)
    out.discard(fn)
    return out


class DeepStamp:
    """numba's source stamp of a kernel, computed when first compared (every callee defined by then)."""

    __slots__ = ("fn",)

    def __init__(self, fn):
        self.fn = fn

    def value(self) -> str:
        return stamp_of(self.fn)

    def __eq__(self, other):
        return self.value() == (other.value() if isinstance(other, DeepStamp) else other)

    def __ne__(self, other):
        return not self.__eq__(other)

    def __hash__(self):
        return hash(self.value())

    def __reduce__(self):  # stored as the plain text
        return (str, (self.value(),))


class KernelLocator(caching.UserProvidedCacheLocator):
    """numba's cache in NUMBA_CACHE_DIR, with the deep stamp and a line-free file name."""

    def __init__(self, py_func, py_file):
        super().__init__(py_func, py_file)
        self._py_func = py_func

    def get_source_stamp(self):
        return DeepStamp(self._py_func)

    def get_disambiguator(self):
        return "k"

    @classmethod
    def from_function(cls, py_func, py_file):
        if not _ours(py_func):
            return None
        return super().from_function(py_func, py_file)


def install() -> None:
    """Put KernelLocator first among numba's locators (idempotent); default the cache to .numba-cache."""
    if not config.CACHE_DIR:
        config.CACHE_DIR = os.path.join(ROOT, ".numba-cache")
    classes = caching.CacheImpl._locator_classes
    if KernelLocator not in classes:
        classes.insert(0, KernelLocator)


# ---------------------------------------------------------------------- signatures
SIGNATURES = os.path.join(ROOT, "atlas_core", "kernel_signatures.txt")
UNREACHED = "(reached by no warm-up run)"


def encode_type(t) -> str:
    """A numba argument type as short text: float64, int64, bool, lit(3), tuple(float64x7),
    array(float64,2,C) and array(float64,1,C,ro) for a read-only array."""
    from numba.core import types as nt

    if isinstance(t, nt.Array):
        return f"array({encode_type(t.dtype)},{t.ndim},{t.layout}{'' if t.mutable else ',ro'})"
    if isinstance(t, nt.IntegerLiteral):
        return f"lit({t.literal_value})"
    if isinstance(t, nt.UniTuple):
        return f"tuple({encode_type(t.dtype)}x{t.count})"
    if isinstance(t, (nt.Float, nt.Integer, nt.Boolean)):
        return str(t)
    raise ValueError(f"no text form for the numba type {t!r}")


def decode_type(text: str):
    """The inverse of encode_type."""
    from numba.core import types as nt

    m = re.fullmatch(r"array\((\w+),(\d+),([CFA])(,ro)?\)", text)
    if m:
        return nt.Array(decode_type(m.group(1)), int(m.group(2)), m.group(3), readonly=bool(m.group(4)))
    m = re.fullmatch(r"lit\((-?\d+)\)", text)
    if m:
        return nt.IntegerLiteral(int(m.group(1)))
    m = re.fullmatch(r"tuple\((\w+)x(\d+)\)", text)
    if m:
        return nt.UniTuple(decode_type(m.group(1)), int(m.group(2)))
    t = getattr(nt, "boolean" if text == "bool" else text, None)
    if not isinstance(t, (nt.Float, nt.Integer, nt.Boolean)):
        raise ValueError(f"unknown numba type text {text!r}")
    return t


def read_signatures(path: str = SIGNATURES) -> dict:
    """{kernel name: [signature, ...]} of the signature list (a line a signature:
    ``module.qualname: type; type; ...``); lines that do not parse are left out."""
    out: dict = {}
    try:
        lines = open(path, encoding="utf-8").read().splitlines()
    except OSError:
        return out
    for line in lines:
        if not line.strip() or line.startswith("#"):
            continue
        name, _, args = line.partition(":")
        if args.strip() == UNREACHED:
            out.setdefault(name.strip(), [])
            continue
        try:
            sig = tuple(decode_type(a.strip()) for a in args.split(";") if a.strip())
        except ValueError:
            continue
        out.setdefault(name.strip(), []).append(sig)
    return out


def write_signatures(path: str = SIGNATURES) -> bool:
    """Write the signatures that the cache indexes hold for every atlas kernel; True if the text changed."""
    lines = [
        "# The argument types every kernel of atlas is compiled for, written by python -m atlas_sim.warmup",
        "# after the warm-up runs (which find them); a fresh clone compiles from this list, in parallel.",
    ]
    for d in sorted(KERNELS, key=name_of):
        if not _ours(d.py_func) or d.py_func.__module__.split(".")[0] not in PACKAGES:
            continue
        idx = _index(d)
        if not idx and d.targetoptions.get("inline") != "always":
            lines.append(f"{name_of(d)}: {UNREACHED}")
        for sig in idx[1] if idx else ():
            try:
                lines.append(f"{name_of(d)}: " + "; ".join(encode_type(t) for t in sig))
            except ValueError:
                continue
    text = "\n".join(lines) + "\n"
    try:
        if open(path, encoding="utf-8").read() == text:
            return False
    except OSError:
        pass
    with open(path + ".tmp", "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(path + ".tmp", path)
    return True


# ---------------------------------------------------------------------- refresh
def kernel_modules() -> list[str]:
    """The modules of the model packages and their subpackages that define kernels (as
    ./atlas finds them)."""
    pat = re.compile(r"from atlas_core\.jit import .*\bkernel\b|atlas_core import .*\bjit\b|atlas_core\.jit\.kernel")
    mods = []
    for pkg in PACKAGES:
        top = os.path.join(ROOT, pkg)
        for d, subdirs, files in os.walk(top):
            subdirs[:] = sorted(s for s in subdirs if os.path.isfile(os.path.join(d, s, "__init__.py")))
            rel = os.path.relpath(d, top)
            prefix = pkg if rel == "." else ".".join([pkg] + rel.split(os.sep))
            for f in sorted(files):
                if f.endswith(".py") and pat.search(open(os.path.join(d, f), encoding="utf-8").read()):
                    mods.append(f"{prefix}.{f[:-3]}")
    return mods


def import_all() -> None:
    for m in kernel_modules():
        importlib.import_module(m)


def name_of_fn(fn) -> str:
    """``module.qualname`` of a kernel's Python function: the kernel's name in scans and the list."""
    return f"{fn.__module__}.{fn.__qualname__}"


def name_of(d) -> str:
    return name_of_fn(d.py_func)


def _index(d):
    """(stamp, signatures) of a kernel's cache index, or None when it has none for this numba."""
    cache = getattr(d, "_cache", None)
    path = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
    if path is None:
        return None
    try:
        with open(path, "rb") as f:
            version = pickle.load(f)
            data = f.read()
    except (FileNotFoundError, EOFError, pickle.UnpicklingError):
        return None
    if version != numba.__version__:
        return None
    try:
        stamp, overloads = pickle.loads(data)
    except Exception:  # noqa: BLE001 - a torn or foreign index is no index
        return None
    return stamp, sorted({key[0] for key in overloads}, key=str)


def _unreached_path() -> str:
    return os.path.join(config.CACHE_DIR, "unreached.txt")


def _read_unreached() -> set:
    try:
        with open(_unreached_path(), encoding="utf-8") as f:
            return {tuple(line.split()) for line in f if line.strip()}
    except OSError:
        return set()


def scan() -> dict:
    """Every kernel of atlas sorted into ``fresh``, ``stale`` ({name: signatures}), ``missing``
    (never compiled) and ``unreached`` (never compiled, and not reached by the last warm-up either).

    A kernel with ``inline="always"`` that has no index of its own is compiled inside its callers,
    and alone only where Python calls it: it is listed under ``inline`` (its stamp is part of its
    callers'; the signature list says whether it is also compiled alone).
    """
    import_all()
    out = {"fresh": [], "stale": {}, "missing": [], "unreached": [], "inline": []}
    unreached = _read_unreached()
    for d in KERNELS:
        if not isinstance(getattr(d, "_cache", None), caching.FunctionCache) or not isinstance(
            d._cache._impl.locator, KernelLocator
        ):
            continue
        idx = _index(d)
        name = name_of(d)
        if idx is None or not idx[1]:
            if d.targetoptions.get("inline") == "always":  # compiled alone only if Python calls it
                out["inline"].append(name)
                continue
            out["unreached" if (name, stamp_of(d.py_func)) in unreached else "missing"].append(name)
        elif idx[0] != stamp_of(d.py_func):
            out["stale"][name] = idx[1]
        else:
            out["fresh"].append(name)
    return out


def note_unreached() -> list[str]:
    """After the warm-up runs: remember the kernels they left uncompiled (with their stamps), so
    that the next refresh does not fly the runs again for them; returns their names."""
    left = scan()
    names = left["missing"] + left["unreached"]
    by_name = {name_of(d): d for d in KERNELS}
    with open(_unreached_path(), "w", encoding="utf-8") as f:
        for n in names:
            f.write(f"{n} {stamp_of(by_name[n].py_func)}\n")
    return names


def _graph(names: list[str]) -> dict:
    """{kernel: the kernels among ``names`` it calls}, for the kernels in ``names``."""
    by_fn = {d.py_func: name_of(d) for d in KERNELS}
    todo = set(names)
    deps = {n: set() for n in names}
    for d in KERNELS:
        n = name_of(d)
        if n in todo:
            deps[n] = {by_fn[c] for c in callees(d.py_func) if by_fn.get(c) in todo and by_fn[c] != n}
    return deps


def _heights(deps: dict) -> dict:
    """The longest chain of callers above each kernel: the ones to start first."""
    callers = {n: set() for n in deps}
    for n, ds in deps.items():
        for c in ds:
            callers[c].add(n)
    memo: dict = {}

    def h(n, busy=()):
        if n not in memo:
            memo[n] = 1 + max((h(c, busy + (n,)) for c in callers[n] if c not in busy), default=0)
        return memo[n]

    return {n: h(n) for n in deps}


_WORK: dict = {}


def _compile_one(name: str) -> tuple[str, int, str]:
    """Compile one kernel for its recorded signatures: (name, compilations, failure or "")."""
    d = _WORK["kernels"][name]
    counter = count_compilations()
    try:
        for sig in _WORK["sigs"][name]:
            d.compile(tuple(sig))
    except Exception as exc:  # noqa: BLE001 - reported; the warm-up runs compile it then
        return name, len(counter.names), f"{type(exc).__name__}: {exc}"
    finally:
        event.unregister("numba:compile", counter)
    return name, len(counter.names), ""


def compile_stale(stale: dict, jobs: int = 2) -> tuple[int, list[str]]:
    """Compile the stale kernels for their recorded signatures, callees first, over ``jobs``
    processes; returns (compilations, failures)."""
    if not stale:
        return 0, []
    _WORK["kernels"] = {name_of(d): d for d in KERNELS}
    _WORK["sigs"] = stale
    deps = _graph(list(stale))
    height = _heights(deps)
    results = []
    if jobs <= 1 or len(stale) == 1:
        done: set = set()
        while len(done) < len(deps):  # callees first; a cycle goes in at once
            ready = [n for n in deps if n not in done and deps[n] <= done] or [n for n in deps if n not in done]
            for n in sorted(ready):
                results.append(_compile_one(n))
                done.add(n)
    else:
        results = _compile_parallel(deps, height, jobs)
    return sum(r[1] for r in results), [f"{r[0]}: {r[2]}" for r in results if r[2]]


def _compile_parallel(deps: dict, height: dict, jobs: int) -> list:
    """Each kernel compiled as soon as its callees are cached, the longest chains first."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    done: set = set()
    running: dict = {}
    results = []
    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("fork")) as pool:
        while len(done) < len(deps):
            waiting = [n for n in deps if n not in done and n not in running.values()]
            ready = sorted((n for n in waiting if deps[n] <= done), key=lambda n: (-height[n], n))
            if not ready and not running:  # a cycle: take its members as they are
                ready = sorted(waiting)
            for n in ready[: max(0, jobs - len(running))]:
                running[pool.submit(_compile_one, n)] = n
            finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for f in finished:
                results.append(f.result())
                done.add(running.pop(f))
    return results


def load_cached() -> int:
    """Load from the cache every fresh signature of every kernel imported so far, now rather than
    at its first call (a node does it before it registers, so that its first step takes as long
    as any other and no watchdog sees the loading). Never compiles: a kernel whose index is not
    fresh is left to its first call. Returns the number of signatures loaded."""
    n = 0
    for d in list(KERNELS):
        if not isinstance(getattr(d, "_cache", None), caching.FunctionCache):
            continue
        idx = _index(d)
        if idx is None or idx[0] != stamp_of(d.py_func):
            continue
        for sig in idx[1]:
            if tuple(sig) not in d.overloads:
                d.compile(tuple(sig))
                n += 1
    return n


def callers_of(names: set) -> set:
    """``names`` and every kernel that calls one of them, transitively: what an edit makes stale."""
    out = set(names)
    grew = True
    while grew:
        grew = False
        for d in KERNELS:
            n = name_of(d)
            if n not in out and any(name_of_fn(c) in out for c in callees(d.py_func)):
                out.add(n)
                grew = True
    return out


def mark_stale(names: set) -> int:
    """Give these kernels' cache indexes a stamp no source has, as an edit to them would (for the
    edit-to-run benchmark, on a copy of the cache); returns how many indexes were rewritten."""
    n = 0
    for d in KERNELS:
        if name_of(d) not in names or not isinstance(getattr(d, "_cache", None), caching.FunctionCache):
            continue
        cf = d._cache._cache_file
        try:
            with open(cf._index_path, "rb") as f:
                pickle.load(f)
                _, overloads = pickle.loads(f.read())
        except (OSError, EOFError, pickle.UnpicklingError):
            continue
        own = cf._source_stamp
        cf._source_stamp = "edited"
        try:
            cf._save_index(overloads)
        finally:
            cf._source_stamp = own
        n += 1
    return n


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(
        prog="python -m atlas_core.kernelcache",
        description="the state of the kernel cache: fresh, stale and never compiled",
    )
    ap.parse_args(argv)
    from atlas_core import kernelcache as kc  # the registry that atlas_core.jit fills, not __main__'s

    kc.install()
    s = kc.scan()
    print(
        f"{len(s['fresh'])} fresh, {len(s['stale'])} stale, {len(s['missing'])} never compiled, "
        f"{len(s['unreached'])} reached by no warm-up run"
    )
    for n in sorted(s["stale"]):
        print("stale   ", n)
    for n in s["missing"]:
        print("missing ", n)
    return 0


if __name__ == "__main__":
    sys.exit(main())
