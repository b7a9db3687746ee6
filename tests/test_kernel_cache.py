"""The kernel cache: each kernel keyed on its own source and its callees', refreshed incrementally.

Independent truths: what a kernel computes after its callee's file was edited (the new callee,
never the old one cached inside the caller), the count of numba compilations in a process, and
the cache's own index files.
"""

import os
import subprocess
import sys

import pytest

from atlas_core import kernelcache

JIT = os.environ.get("NUMBA_DISABLE_JIT", "0") == "0"
pytestmark = pytest.mark.skipif(not JIT, reason="kernels run interpreted")

INNER = """
from atlas_core.jit import kernel

SCALE = {scale}


@kernel
def inner(x):
    return x * SCALE{extra}
"""

OUTER = """
from atlas_core.jit import kernel
import kc_inner


@kernel
def outer(x):
    return kc_inner.inner(x) + 1.0


@kernel
def alone(x):
    return x - 1.0
"""

# one process: import the kernels, refresh the stale ones as ./atlas does, then call them
SCRIPT = """
import json, sys
sys.path.insert(0, sys.argv[1])
from atlas_core import kernelcache as kc
from atlas_core.jit import count_compilations
import kc_inner, kc_outer
state = kc.scan()
mine = {"fresh": sorted(n for n in state["fresh"] if n.startswith("kc_")),
        "stale": sorted(n for n in state["stale"] if n.startswith("kc_")),
        "missing": sorted(n for n in state["missing"] if n.startswith("kc_"))}
done, failures = kc.compile_stale({n: state["stale"][n] for n in mine["stale"]}, jobs=2)
counter = count_compilations()
out = kc_outer.outer(2.0), kc_outer.alone(2.0)
print(json.dumps({"state": mine, "recompiled": done, "failures": failures,
                  "compiled_in_call": sorted(set(counter.names)), "out": out}))
"""


def _write(d, scale, extra=""):
    with open(os.path.join(d, "kc_inner.py"), "w") as f:
        f.write(INNER.format(scale=scale, extra=extra))


def _run(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), PYTHONDONTWRITEBYTECODE="1")
    r = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(tmp_path / "src")], env=env, capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr[-3000:]
    import json

    return json.loads(r.stdout.strip().splitlines()[-1])


def test_an_edit_recompiles_exactly_the_edited_kernel_and_its_callers(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    _write(src, 3.0)
    (src / "kc_outer.py").write_text(OUTER)
    # GIVEN a cold cache: the kernels are compiled when first called, and cached
    first = _run(tmp_path)
    assert first["state"]["missing"] == ["kc_inner.inner", "kc_outer.alone", "kc_outer.outer"]
    assert first["out"] == [7.0, 1.0]
    # WHEN nothing changed: everything is fresh and no call compiles
    again = _run(tmp_path)
    assert again["state"]["fresh"] == ["kc_inner.inner", "kc_outer.alone", "kc_outer.outer"]
    assert again["compiled_in_call"] == []
    # WHEN a comment is added outside every kernel, shifting the kernels' lines
    _write(src, 3.0)
    (src / "kc_inner.py").write_text("# a comment\n\n" + (src / "kc_inner.py").read_text() + "\n# another\n")
    shifted = _run(tmp_path)
    # THEN nothing is stale (numba alone would have dropped every kernel of the file)
    assert shifted["state"]["stale"] == [] and shifted["compiled_in_call"] == []
    # WHEN the callee's file changes a constant the callee freezes
    _write(src, 5.0)
    edited = _run(tmp_path)
    # THEN the callee and its caller are stale, not the kernel that does not call it
    assert edited["state"]["stale"] == ["kc_inner.inner", "kc_outer.outer"]
    assert edited["state"]["fresh"] == ["kc_outer.alone"]
    assert not edited["failures"] and edited["recompiled"] >= 2
    # AND after the refresh the caller computes with the new callee and nothing compiles in the call
    assert edited["out"] == [11.0, 1.0]
    assert edited["compiled_in_call"] == []
    # WHEN the callee's body changes
    _write(src, 5.0, extra=" + 0.5")
    body = _run(tmp_path)
    assert body["state"]["stale"] == ["kc_inner.inner", "kc_outer.outer"]
    assert body["out"] == [11.5, 1.0] and body["compiled_in_call"] == []


def test_the_stamp_follows_callees_through_the_python_entries_of_frames():
    # GIVEN a kernel that calls atlas_core.frames.qmul (a Python entry with an overload)
    from atlas_core import frames
    from atlas_gnc import navigation

    kernels = {kernelcache.name_of(d): d for d in kernelcache.KERNELS}
    # THEN the kernel behind the entry is among the callees the stamp covers
    found = set()
    for d in kernelcache.KERNELS:
        found |= kernelcache.callees(d.py_func)
    assert frames.qmul_to.py_func in found
    # AND every atlas kernel has a stamp, which is stable within a process
    assert kernels and navigation.propagate.py_func in {d.py_func for d in kernels.values()}
    s = kernelcache.stamp_of(navigation.propagate.py_func)
    assert s == kernelcache.stamp_of(navigation.propagate.py_func) and len(s) == 64


def test_the_warm_cache_of_atlas_is_fresh():
    # GIVEN the cache that ./atlas refreshed before this test run
    state = kernelcache.scan()
    # THEN no kernel is stale or new: no run, node or test of this suite compiles
    assert state["stale"] == {} and state["missing"] == [], (state["stale"], state["missing"])
    assert len(state["fresh"]) > 100


def test_the_signature_list_holds_everything_the_warm_up_runs_compile():
    # GIVEN the cache that ./atlas refreshed (on a fresh clone: from the signature list alone)
    from atlas_core.jit import count_compilations
    from atlas_sim import warmup

    counter = count_compilations()
    # WHEN the warm-up runs and hooks are flown
    failures = warmup.fly()
    # THEN they compile nothing: the list names every kernel and signature production uses
    assert failures == []
    assert counter.names == [], (
        "not in atlas_core/kernel_signatures.txt (python -m atlas_sim.warmup --full "
        f"writes it): {sorted(set(counter.names))}"
    )


NODE = """
import json, sys
from atlas_core import kernelcache
from atlas_core.jit import count_compilations
from atlas_sim.run.runtime import ModuleHost, build_module
from atlas_sim.run.scenario import load
from atlas_sim.run.schedule import Plan
scen = load(sys.argv[1]); plan = Plan(scen); name = sys.argv[2]
host = ModuleHost(name, build_module(scen, plan, name), plan.inputs[name], plan.outputs[name])
counter = count_compilations()
n = kernelcache.load_cached()
held = sum(len(d.overloads) for d in kernelcache.KERNELS)
host.step(0, frozenset(plan.outputs[name]), {})
later = sum(len(d.overloads) for d in kernelcache.KERNELS) - held
print(json.dumps({"loaded": n, "compiled": counter.names, "loaded_in_step": later}))
"""


@pytest.mark.parametrize("role", ["act", "gnc"])
def test_a_node_loads_its_kernels_before_its_first_step(role):
    # GIVEN a module built as the node runtime builds it, WHEN it loads its kernels (as a node does
    # before it registers) THEN nothing compiles, and its first step finds every kernel loaded
    import json

    r = subprocess.run(
        [sys.executable, "-c", NODE, os.path.join(kernelcache.ROOT, "scenarios", "terminal.yaml"), role],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=kernelcache.ROOT,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["loaded"] > 10 and out["compiled"] == []
    assert out["loaded_in_step"] == 0  # no kernel loading left in the step (0.8 s for act before)


SAVED_CHECK = """
import pickle, sys
from atlas_core import kernelcache as kc
kc.import_all()
saved = dict(kc.saved_stamps())
kc._SAVED, kc._STAMPS, kc._NAMED = {}, {}, {}  # the stamps again from the sources
fresh = {kc.name_of(d): kc.stamp_of(d.py_func) for d in kc.KERNELS}
assert fresh and all(saved.get(n) == v for n, v in fresh.items()), sorted(n for n in fresh if saved.get(n) != fresh[n])
# a table whose sources differ (an edit since the warm-up: one file's mtime) is not used
path = sys.argv[1] + "/" + kc.STAMP_TABLE
kc.config.CACHE_DIR = sys.argv[1]
kc.save_stamps()
table = pickle.load(open(path, "rb"))
f, mtime, size = table["sources"][0]
table["sources"] = ((f, mtime + 1, size),) + table["sources"][1:]
pickle.dump(table, open(path, "wb"))
kc._SAVED = None
assert kc.saved_stamps() == {}
print("ok")
"""


def test_the_saved_stamps_are_the_sources_stamps_and_an_edit_voids_them(tmp_path):
    # GIVEN the stamp table the warm-up of ./atlas saved (read by every process that loads kernels)
    # THEN it holds, for every kernel, the stamp its sources give, and it is not used once a
    # source file differs from the one it was made from
    r = subprocess.run([sys.executable, "-c", SAVED_CHECK, str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stdout + r.stderr
