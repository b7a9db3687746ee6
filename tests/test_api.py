"""The Python API: a run's summary, topics as DataFrames (checked against rosbags' own
decoding of the bag), events, figures and analysis, and load() of the same run."""

import os
from pathlib import Path

import numpy as np
import pytest
import yaml

import atlas_sim.api as atlas

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TERMINAL = os.path.join(ROOT, "scenarios", "terminal.yaml")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return atlas.run(
        TERMINAL,
        seed=3,
        out=str(tmp_path_factory.mktemp("api") / "run"),
        set={"modules.gnc.params.control.terminal.lateral.kd": 0.3},
    )


def _rosbags_messages(bag_dir, topic):
    from rosbags.highlevel import AnyReader

    with AnyReader([Path(bag_dir)]) as r:
        conns = [c for c in r.connections if c.topic == topic]
        return [r.deserialize(raw, c.msgtype) for c, _t, raw in r.messages(connections=conns)]


def test_summary_as_attributes(run):
    # GIVEN a composed terminal run WHEN read through the API THEN the summary fields are attributes
    assert run.outcome == "landed"
    assert run.seed == 3 and run.mode == "composed"
    assert run.touchdown["within_criteria"] is True
    assert run.summary["digest"] == run.digest
    with pytest.raises(AttributeError, match="summary keys"):
        _ = run.no_such_figure


@pytest.mark.parametrize(
    "topic", ["/atlas/dke/truth", "/atlas/gnc/telemetry", "/atlas/act/telemetry", "/atlas/sen/craters"]
)
def test_topic_frames_equal_rosbags(run, topic):
    df = run.topic(topic)
    msgs = _rosbags_messages(run.bag_dir, topic)
    assert len(df) == len(msgs) > 0
    t_s = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in msgs])
    np.testing.assert_allclose(df.index.to_numpy(), t_s, rtol=0, atol=1e-9)
    assert df.index.name == "t_s"
    m0 = msgs[len(msgs) // 2]
    row = df.iloc[len(msgs) // 2]
    for name in df.columns:
        field, _, idx = name.partition("[")
        value = getattr(m0, field)
        if idx:  # an element by its index, or by its name (rejected[star_tracker])
            label = idx[:-1]
            i = int(label) if label.isdigit() else list(m0.sensor_names).index(label)
            value = value[i] if i < len(value) else np.nan
        if isinstance(value, str):
            assert row[name] == value
        elif not (isinstance(value, float) and np.isnan(value)):
            assert float(row[name]) == pytest.approx(float(value), rel=0, abs=0), name


def test_array_columns_carry_field_names_and_units(run):
    truth = run.topic("/atlas/dke/truth")
    for c in ("r_bl_l_m[0]", "r_bl_l_m[2]", "v_bl_l_mps[2]", "q_lb[0]", "altitude_m", "mass_kg"):
        assert c in truth.columns
    # the altitude at the last truth sample is the touchdown one (a few metres at most)
    assert truth["altitude_m"].iloc[-1] < 5.0


def test_telemetry_names_its_sensors(run):
    # GIVEN the GNC telemetry, whose rejected/accepted counts are per sensor of sensor_names
    df = run.topic("/atlas/gnc/telemetry")
    last = _rosbags_messages(run.bag_dir, "/atlas/gnc/telemetry")[-1]
    names = list(last.sensor_names)
    assert "star_tracker" in names
    # THEN a column per sensor, by name, with rosbags' counts, and no unlabelled element left
    for i, name in enumerate(names):
        assert int(df[f"rejected[{name}]"].iloc[-1]) == last.rejected[i]
        assert int(df[f"accepted[{name}]"].iloc[-1]) == last.accepted[i]
    assert not [c for c in df.columns if c.startswith(("rejected[", "accepted[")) and c[9:-1].isdigit()]


def test_unnamed_or_varying_elements_keep_their_index():
    from atlas_sim.api import _frame
    from atlas_sim.analysis.bagread import ARRAY_LABELS

    labels = ARRAY_LABELS["atlas_msgs/msg/GncTelemetry"]
    names = np.empty(2, dtype=object)
    names[0], names[1] = ("imu", "lcns"), ("imu", "doppler")  # the names change in the run
    cols = {"t_ns": np.array([0, 1]), "rejected": np.array([[0, 1], [2, 3]]), "sensor_names": names}
    df = _frame(cols, labels)
    assert ["rejected[0]", "rejected[1]", "sensor_names"] == list(df.columns)
    names[1] = ("imu", "lcns")  # the same names throughout
    assert ["rejected[imu]", "rejected[lcns]"] == list(_frame(cols, labels).columns)


def test_events_and_unknown_topic(run):
    from atlas_sim.events import describe

    ev = run.events
    assert list(ev.columns) == ["source", "kind", "text", "detail"]
    assert "touchdown" in set(ev["kind"]) or run.outcome == "landed"
    # each event says its detail in words: the mode entered, not only "gnc mode"
    for _t, e in ev.iterrows():
        assert e["text"] == describe(e["kind"], e["detail"])
        if e["kind"] == "mode":
            assert f"-> {e['detail']['to']}" in e["text"]
    with pytest.raises(KeyError, match="not in this bag"):
        run.topic("/no/such/topic")


def test_read_all_covers_every_topic(run):
    frames = run.read_all()
    assert set(frames) == set(run.topics)
    for topic, n in run.summary["messages"].items():
        if topic in frames:
            assert len(frames[topic]) == n, topic


def test_plot_returns_figures(run):
    import matplotlib.figure

    for kind in ("trajectory", "velocities", "nav_error"):
        assert isinstance(run.plot(kind), matplotlib.figure.Figure)
    with pytest.raises(ValueError, match="unknown plot"):
        run.plot("nope")


def test_run_writes_the_scenario_and_params_as_run(run):
    from tests.helpers import run_records

    scenario_text, params_text = run_records(run.path)
    assert yaml.safe_load(scenario_text)["modules"]["gnc"]["params"]["control"]["terminal"]["lateral"]["kd"] == 0.3
    gnc = yaml.safe_load(params_text)["modules"]["gnc"]["params"]
    assert gnc["control"]["terminal"]["lateral"]["kd"] == 0.3 and gnc["control"]["terminal"]["vertical"]["kd"] == 0.8


def test_load_is_the_same_run(run, tmp_path):
    again = atlas.load(run.bag_dir)
    assert again.path == run.path and again.digest == run.digest
    m = again.analyze(out=str(tmp_path / "analysis"))
    assert os.path.exists(tmp_path / "analysis" / "report.html")
    assert m["summary"]["outcome"] == "landed"


def test_load_refuses_a_folder_without_a_run(tmp_path):
    with pytest.raises(atlas.AtlasError, match="no atlas run"):
        atlas.load(str(tmp_path))


def test_run_refuses_an_unusable_directory_and_a_bad_set(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(atlas.AtlasError, match="cannot run"):
        atlas.run(TERMINAL, out=str(blocker / "run"))
    with pytest.raises(atlas.AtlasError, match="modules.gnc.params.nope"):
        atlas.run(TERMINAL, out=str(tmp_path / "r"), set={"modules.gnc.params.nope": 1})
