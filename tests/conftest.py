import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

# The kernels any test compiles in the pytest process: none should be (./atlas compiled them
# all before the run); a name listed at the end belongs in a package's warm-up hook.
_COMPILED = None


def pytest_sessionstart(session):
    global _COMPILED
    if os.environ.get("NUMBA_DISABLE_JIT", "0") == "0":
        from atlas_core.jit import count_compilations
        _COMPILED = count_compilations()


def pytest_terminal_summary(terminalreporter):
    if _COMPILED is not None and _COMPILED.names:
        names = sorted(set(_COMPILED.names))
        terminalreporter.write_line(f"atlas: kernels compiled during the tests ({len(names)}): {', '.join(names)}")
