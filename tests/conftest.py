import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

# The kernels any test compiles in a pytest process: none should be (./atlas compiled them all
# before the run); a name listed at the end belongs in a package's warm-up hook. Under pytest-xdist
# each worker counts its own and hands the names to the controller, which prints them once.
_COMPILED = None
_WORKER_NAMES: list[str] = []


def pytest_sessionstart(session):
    global _COMPILED
    if os.environ.get("NUMBA_DISABLE_JIT", "0") == "0":
        from atlas_core.jit import count_compilations

        _COMPILED = count_compilations()


def pytest_sessionfinish(session):
    workeroutput = getattr(session.config, "workeroutput", None)
    if workeroutput is not None and _COMPILED is not None:
        workeroutput["atlas_compiled"] = sorted(set(_COMPILED.names))


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    _WORKER_NAMES.extend(getattr(node, "workeroutput", {}).get("atlas_compiled", ()))


def pytest_terminal_summary(terminalreporter):
    names = set(_WORKER_NAMES)
    if _COMPILED is not None:
        names.update(_COMPILED.names)
    if names:
        terminalreporter.write_line(
            f"atlas: kernels compiled during the tests ({len(names)}): {', '.join(sorted(names))}"
        )


# ``./atlas test -m quick``: the in-process tests of every package (models, codecs, schedule,
# scenario checks, analysis, linear analysis, statistics, lint), for an edit-test loop; a test
# marked ``slow`` in these files is left to the full suite.
QUICK_FILES = frozenset(
    """
    act_command act_main_engine act_module act_propellant act_rcs act_rcs_geometry
    dke_dynamics dke_gravity dke_kernels dke_module dke_orbit dke_profile dke_slosh dke_touchdown
    sen_absnav sen_hda sen_imu sen_lcns sen_module sen_ranging sen_relnav sen_star_tracker
    gnc_allocation gnc_core gnc_guidance gnc_navigation gnc_units
    core_frames msgs_cdr protocol_codec protocol_doc events framework_schedule layout lint foxglove_layout
    analyze api viz linear_margins linear_plant linear_plots mc_tune_agree
""".split()
)


def pytest_collection_modifyitems(config, items):
    for item in items:
        stem = item.path.stem.removeprefix("test_")
        if stem in QUICK_FILES and item.get_closest_marker("slow") is None:
            item.add_marker(pytest.mark.quick)
