"""The transport benchmark's smallest case: today's setting, one writer and one reader process,
a few hundred messages; the JSON has sane figures and no process is left behind."""

import json
import subprocess
import sys

from atlas_sim.bench import transport


def test_smallest_case(tmp_path):
    out = tmp_path / "transport.json"
    cmd = [sys.executable, "-m", "atlas_sim.bench.transport", "--settings", "atlas", "--readers", "1"]
    cmd += ["--n", "200", "--ping", "50", "--warm", "20", "--repeats", "1", "--json", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stdout + res.stderr
    doc = json.loads(out.read_text())
    row = doc["summary"]["atlas"]["R1"]
    for key in ("cpu_us_per_round", "wall_us_per_round", "rtt_us", "vcsw_per_round"):
        assert 0 < row[key]["min"] <= row[key]["median"], (key, row[key])
    # a round costs more than nothing and less than a scheduler tick's worth of CPU per hop
    assert 10 < row["cpu_us_per_hop"]["median"] < 20_000
    assert row["wall_us_per_round"]["median"] < 50_000
    assert row["shm_segment_bytes"], "the SHM transport maps a Fast DDS segment"
    assert row["resends"] == 0 and not row["dds_errors"]
    assert doc["params"]["n"] == 200 and doc["leftover_processes"] == []
    assert "atlas" in res.stdout  # the table


def test_profiles_parse():
    """Every profile the tool writes is well-formed XML with the default writer and reader profiles."""
    import xml.etree.ElementTree as ET

    for name, group in transport.GROUPS.items():
        root = ET.fromstring(group.profile())
        tags = {el.tag.split("}")[-1] for el in root.iter()}
        assert {"data_writer", "data_reader"} <= tags, name
        if group.shm is not None:
            assert {"segment_size", "port_queue_capacity", "useBuiltinTransports"} <= tags
