"""The venv that ./atlas sets up imports atlas from any folder, without ./atlas's environment:
the packages are installed from pyproject.toml, and atlas_msgs loads by its RUNPATH and the
start-up hook (a notebook on the venv's kernel, or a user's script in a folder of their own)."""

from __future__ import annotations

import os
import subprocess
import sys

from tests.helpers import ROOT

SCRIPT = """
import atlas_msgs.msg, atlas_sim.api, atlas_core.frames
from rclpy.serialization import deserialize_message, serialize_message
m = atlas_msgs.msg.Event()
m.source = "dke"
print(os.path.dirname(atlas_sim.__file__), deserialize_message(serialize_message(m), type(m)) == m)
"""


def test_the_venv_interpreter_imports_atlas_from_another_folder(tmp_path):
    env = {
        k: v
        for k, v in os.environ.items()
        if k
        not in (
            "PYTHONPATH",
            "LD_LIBRARY_PATH",
            "AMENT_PREFIX_PATH",
            "ATLAS_ROOT",
            "NUMBA_CACHE_DIR",
            "_ROS_WHEELS_BOOTSTRAP_COMPLETE",
        )
    }
    r = subprocess.run(
        [os.path.join(sys.prefix, "bin", "python"), "-c", "import os\n" + SCRIPT],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    where, same = r.stdout.split()
    assert same == "True"
    assert os.path.isfile(os.path.join(where, "api.py"))
    if not os.path.islink(os.path.join(ROOT, ".venv")):  # a checkout that owns its venv imports itself
        assert os.path.realpath(where) == os.path.realpath(os.path.join(ROOT, "atlas_sim"))
