"""The bag side of a replay: the recorded messages, and the recorded scenario with --set changes."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import yaml

from atlas_core.config import ConfigError
from atlas_core.interfaces import CLOCK_TOPIC
from atlas_sim.replay.errors import ReplayError


@dataclasses.dataclass
class Recording:
    """What a bag holds for a replay: the scenario text and every message, per topic in stamp order."""

    path: str
    metadata: dict[str, str]
    types: dict[str, str]  # topic -> message type
    messages: dict[str, list[tuple[int, bytes]]]  # topic -> [(stamp ns, canonical CDR bytes)]
    t_end_ns: int  # last /clock instant (the last stop of the run)

    @property
    def scenario_yaml(self) -> str:
        return self.metadata["atlas.scenario_yaml"]


def load_recording(bag: str) -> Recording:
    """Read a run's bag (the directory, or the run directory holding ``bag/``)."""
    p = Path(bag)
    if p.is_dir() and not (p / "metadata.yaml").exists() and (p / "bag" / "metadata.yaml").exists():
        p = p / "bag"
    meta_path = p / "metadata.yaml"
    if not meta_path.exists():
        raise ReplayError(f"{bag}: not a rosbag2 directory (no metadata.yaml)")
    try:
        info = yaml.safe_load(meta_path.read_text())["rosbag2_bagfile_information"]
    except (yaml.YAMLError, KeyError, TypeError) as exc:
        raise ReplayError(f"{meta_path}: unreadable bag metadata: {exc}") from exc
    custom = {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}
    if "atlas.scenario_yaml" not in custom:
        raise ReplayError(f"{bag}: the bag metadata has no atlas.scenario_yaml (not an atlas run?)")
    from rosbags.rosbag2 import Reader

    messages: dict[str, list[tuple[int, bytes]]] = {}
    types: dict[str, str] = {}
    try:
        with Reader(p) as reader:
            for conn in reader.connections:
                types[conn.topic] = conn.msgtype
                messages.setdefault(conn.topic, [])
            for conn, t_ns, raw in reader.messages():
                messages[conn.topic].append((int(t_ns), bytes(raw)))
    except Exception as exc:  # noqa: BLE001 - any reader failure is a bag error
        raise ReplayError(f"{bag}: cannot read the bag: {type(exc).__name__}: {exc}") from exc
    for lst in messages.values():
        lst.sort(key=lambda x: x[0])  # stable: the recording order within one stamp
    clock = messages.get(CLOCK_TOPIC) or []
    t_end = clock[-1][0] if clock else max((m[-1][0] for m in messages.values() if m), default=-1)
    return Recording(str(p), custom, types, messages, t_end)


def apply_set(raw: dict, assignment: str) -> None:
    """Apply ``a.b.c=VALUE`` (VALUE parsed as YAML) to a scenario mapping, in place
    (atlas_sim.run.scenario's ``--set``, shared with ``./atlas run`` and ``./atlas mc``)."""
    from atlas_sim.run.scenario import parse_assignment, set_path

    try:
        set_path(raw, *parse_assignment(assignment))
    except ConfigError as exc:
        raise ReplayError(str(exc)) from exc


def scenario_of(rec: Recording, sets=(), seed: int | None = None):
    """The scenario of the recorded run, with the --set changes."""
    from atlas_sim.run.scenario import parse

    try:
        raw = yaml.safe_load(rec.scenario_yaml)
    except yaml.YAMLError as exc:
        raise ReplayError(f"{rec.path}: atlas.scenario_yaml is not valid YAML: {exc}") from exc
    if not isinstance(raw, dict):
        raise ReplayError(f"{rec.path}: atlas.scenario_yaml is not a mapping")
    for s in sets:
        apply_set(raw, s)
    try:
        scen = parse(raw, f"{rec.path}:atlas.scenario_yaml")
    except ConfigError as exc:
        raise ReplayError(f"scenario of the bag refused: {exc}") from exc
    return scen.with_seed(seed) if seed is not None else scen
