"""The shipped Foxglove layout: it is what atlas_sim.bag.foxglove_layout builds, it parses, and
every topic and field it names exists in a recorded bag."""

import json
import os
import re


from atlas_sim.bag import foxglove_layout

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _walk(node, found):
    if isinstance(node, dict):
        for k, v in node.items():
            if k == "value" and isinstance(v, str) and v.startswith("/"):
                found["paths"].add(v)
            elif k == "topics" and isinstance(v, dict):
                found["topics"].update(v)
            elif k in ("topicToRender", "followTf", "imageTopic", "calibrationTopic") and isinstance(v, str):
                found[k].add(v)
            _walk(v, found)
    elif isinstance(node, list):
        for v in node:
            _walk(v, found)


def _names():
    with open(foxglove_layout.LAYOUT_PATH) as fh:
        layout = json.load(fh)
    found = {"paths": set(), "topics": set(), "topicToRender": set(), "followTf": set(), "imageTopic": set()}
    found["calibrationTopic"] = set()
    _walk(layout, found)
    return layout, found


def test_committed_layout_is_the_built_one():
    with open(foxglove_layout.LAYOUT_PATH) as fh:
        assert fh.read() == foxglove_layout.layout_json(), "run ./atlas python -m atlas_sim.bag.foxglove_layout"


def test_layout_names_only_recorded_topics_and_fields(tmp_path):
    from atlas_sim.analysis.bagread import topic_types
    from atlas_sim.modes.composed import run_composed
    from atlas_io.typestore import typestore
    from atlas_sim.run.scenario import load
    import dataclasses

    scen = load(
        os.path.join(ROOT, "scenarios", "terminal.yaml"),
        sets=["modules.sen.params.camera.render=true", "modules.sen.params.camera.resolution_px=64"],
    )
    run_composed(dataclasses.replace(scen, t_max_ns=3_000_000_000), str(tmp_path / "run"))
    types = topic_types(str(tmp_path / "run" / "bag"))
    layout, found = _names()
    assert layout["version"] == 1 and layout["content"]
    assert found["paths"] and found["topics"]
    assert found["imageTopic"] == {"/atlas/sen/crater_camera/image", "/atlas/sen/vo_camera/image"}
    for topic in found["topics"] | found["topicToRender"] | found["imageTopic"] | found["calibrationTopic"]:
        assert topic in types, topic
    store = typestore()
    for path in found["paths"]:
        topic, _, fields = path.partition(".")
        assert topic in types, path
        typename = types[topic]
        for part in fields.split("."):
            name = re.sub(r"\[\d+\]$", "", part)
            defs = dict(store.fielddefs[typename][1])
            assert name in defs, path
            node, arg = defs[name]
            if node == 2:  # nested message
                typename = arg
    assert found["followTf"] == {"lander"}
