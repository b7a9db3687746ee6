"""Shared helpers of the framework tests."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FALLING = os.path.join(ROOT, "tests", "scenarios", "falling.yaml")


def atlas(*args, timeout=300, **kw):
    """Run the atlas CLI in a subprocess (the environment of ./atlas is inherited)."""
    return subprocess.run(
        [sys.executable, "-m", "atlas_sim.cli", *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout, **kw
    )


def summary(out_dir):
    with open(os.path.join(out_dir, "summary.json")) as fh:
        return json.load(fh)


def write_scenario(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def falling_variant(tmp_path, name="variant.yaml", **dke_params):
    """The falling scenario with other DKE params (e.g. a longer drop, an injected failure)."""
    import yaml

    with open(FALLING) as fh:
        raw = yaml.safe_load(fh)
    raw["modules"]["dke"]["params"].update(dke_params)
    p = tmp_path / name
    p.write_text(yaml.safe_dump(raw))
    return str(p)


def read_topics(bag, topics):
    """{topic: [(t_ns, message), ...]} of the given topics of a bag, decoded with rosbags."""
    from pathlib import Path

    from rosbags.highlevel import AnyReader

    from atlas_io.typestore import typestore

    got = {t: [] for t in topics}
    with AnyReader([Path(bag)], default_typestore=typestore()) as reader:
        conns = [c for c in reader.connections if c.topic in got]
        for c, t, raw in reader.messages(connections=conns):
            got[c.topic].append((t, reader.deserialize(raw, c.msgtype)))
    return got


def other_vehicle(tmp_path, name="terminal_other_vehicle.yaml"):
    """scenarios/terminal.yaml with another vehicle: engines reordered (the post-staging pair is
    1 and 2), stronger engines, another RCS circle and thrust, heavier. A candidate that reads its
    vehicle from the run's vehicle data flies it; one with figures of its own does not match it."""
    import yaml

    with open(os.path.join(ROOT, "scenarios", "terminal.yaml")) as fh:
        raw = yaml.safe_load(fh)
    raw["name"] = "terminal_other_vehicle"
    raw["vehicle"].update(
        {
            "engine_positions_B_m": [[0.0, 0.0, 0.0], [0.0, 0.6, 0.0], [0.0, -0.6, 0.0]],
            "engine_thrust_max_N": 6500.0,
            "rcs_thrust_N": 260.0,
            "rcs_radius_m": 1.9,
            "rcs_x_high_m": 2.7,
            "dry_mass_kg": 4000.0,
        }
    )
    p = tmp_path / name
    p.write_text(yaml.safe_dump(raw))
    return str(p)


def run_records(out_dir) -> tuple[str, str]:
    """(scenario.yaml, params.yaml) of a run directory, each checked equal to the text the bag's
    metadata holds (atlas.scenario_yaml, atlas.params_yaml), with an independent YAML reader."""
    import yaml

    with open(os.path.join(out_dir, "bag", "metadata.yaml")) as fh:
        custom = yaml.safe_load(fh)["rosbag2_bagfile_information"]["custom_data"]
    texts = []
    for name, key in (("scenario.yaml", "atlas.scenario_yaml"), ("params.yaml", "atlas.params_yaml")):
        with open(os.path.join(out_dir, name)) as fh:
            text = fh.read()
        assert text == custom[key], f"{name} differs from the bag's {key}"
        texts.append(text)
    return texts[0], texts[1]


def readme_mismatches(readme, pattern: str, measured: dict) -> list[str]:
    """The figures a README quotes (the groups of ``pattern``, searched in its text with the lines
    joined) that differ from ``measured`` (name -> the run's value, in the groups' order) by more
    than half a unit of their last printed digit; [] when every one is the run's."""
    import re
    from pathlib import Path

    text = " ".join(Path(readme).read_text().split())
    m = re.search(pattern, text)
    assert m, f"{readme}: the paragraph of quoted figures changed its form"
    assert len(m.groups()) == len(measured)
    wrong = []
    for (name, value), quoted in zip(measured.items(), m.groups()):
        decimals = len(quoted.partition(".")[2])
        if abs(float(quoted) - value) > 0.5 * 10.0**-decimals + 1e-12:
            wrong.append(f"{name}: README {quoted}, run {value:.4g}")
    return wrong


def node_pid(out_dir, name: str, timeout: float = 60.0) -> int:
    """The pid of the run's process ``name`` (``dke``, ``recorder``, ...): the launcher writes it to
    ``RUN_DIR/logs/<name>.pid`` as it starts the process (forked or exec'd)."""
    path = os.path.join(str(out_dir), "logs", f"{name}.pid")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with open(path) as fh:
                text = fh.read().strip()
            if text:
                return int(text)
        except OSError:
            pass
        time.sleep(0.05)
    raise AssertionError(f"no {path} within {timeout:g} s")


def run_pids(out_dir) -> dict[str, int]:
    """{name: pid} of every process the launcher started for the run."""
    logs = os.path.join(str(out_dir), "logs")
    return {
        f[: -len(".pid")]: int(open(os.path.join(logs, f)).read())
        for f in sorted(os.listdir(logs))
        if f.endswith(".pid")
    }


def alive(pid: int) -> bool:
    """The process exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False
