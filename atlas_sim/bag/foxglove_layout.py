"""The Foxglove layout shipped with atlas (docs/foxglove/atlas_layout.json), built with foxglove-sdk.

Purpose
    One layout for bags and for the live view: the 3D panel in the site frame (truth and
    estimated lander, flown and estimated paths, engine thrust, RCS firings, site, HDA
    targets, matched craters), plots of altitude, velocities, attitude, throttle and
    navigation error against 3 sigma, the event log, and an Image panel per navigation
    camera (their images are recorded where the run renders them: camera.render).
    ``./atlas python -m atlas_sim.bag.foxglove_layout`` rewrites the file; a test checks that
    the committed file is what this module builds and that it names only recorded topics.
"""

from __future__ import annotations

import os
import sys

from atlas_core.interfaces import T_ACT_TEL, T_CRATER_IMAGE, T_CRATER_INFO, T_ME, T_TRUTH, T_VO_IMAGE, T_VO_INFO
from atlas_sim.bag import viz

LAYOUT_PATH = os.path.join(
    os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
    "docs",
    "foxglove",
    "atlas_layout.json",
)


def _plot(fl, title: str, paths: list[tuple[str, str]], y_label: str):
    return fl.PlotPanel(
        title=title,
        config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=p, label=lbl) for p, lbl in paths], show_legend=True, y_axis_label=y_label
        ),
    )


def build():
    """The layout (a foxglove.layouts.Layout)."""
    import foxglove.layouts as fl

    three_d = fl.ThreeDeePanel(
        title="Descent (site frame: east, north, up)",
        config=fl.ThreeDeeConfig(
            fixed_frame="site",
            follow_tf="lander",
            camera_state=fl.ThreeDeeCameraState(distance=300.0, perspective=True, phi=60.0),
            topics={
                viz.POSE_T: fl.BaseRendererPoseTopicSettings(visible=True, type="axis", axis_scale=5.0),
                viz.POSE_E: fl.BaseRendererPoseTopicSettings(visible=True, type="arrow", color="#4d80ff"),
                viz.PATH_T: fl.BaseRendererPosesTopicSettings(
                    visible=True, type="line", line_width=1.0, gradient=("#ffffff", "#ff8c1a")
                ),
                viz.PATH_E: fl.BaseRendererPosesTopicSettings(
                    visible=True, type="line", line_width=1.0, gradient=("#ffffff", "#4d80ff")
                ),
                viz.MARK_T: fl.BaseRendererRosMarkerTopicSettings(visible=True),
                viz.MARK_E: fl.BaseRendererRosMarkerTopicSettings(visible=True),
            },
        ),
    )
    altitude = _plot(fl, "Altitude", [(f"{T_TRUTH}.altitude_m", "altitude [m]")], "m")
    velocity = _plot(
        fl,
        "Velocity relative to the surface (L)",
        [(f"{T_TRUTH}.v_bl_l_mps[{i}]", f"v_{a} [m/s]") for i, a in enumerate("enu")],
        "m/s",
    )
    attitude = _plot(
        fl,
        "Attitude q_LB and body rate",
        [(f"{T_TRUTH}.q_lb[{i}]", f"q_lb[{i}]") for i in range(4)]
        + [(f"{T_TRUTH}.omega_bi_b_radps[{i}]", f"omega_{a} [rad/s]") for i, a in enumerate("xyz")],
        "-",
    )
    throttle = _plot(
        fl,
        "Main engines: throttle command and thrust",
        [(f"{T_ME}.throttle[{i}]", f"throttle {i + 1}") for i in range(3)],
        "-",
    )
    thrust = _plot(
        fl, "Main-engine thrust", [(f"{T_ACT_TEL}.thrust_me_n[{i}]", f"engine {i + 1} [N]") for i in range(3)], "N"
    )
    nav = _plot(
        fl,
        "Navigation error (estimate - truth, I) and 3 sigma",
        [(f"{viz.NAV_P}.vector.{a}", f"err {a} [m]") for a in "xyz"]
        + [(f"{viz.NAV_P3}.vector.{a}", f"3 sigma {a} [m]") for a in "xyz"],
        "m",
    )
    navv = _plot(
        fl,
        "Velocity error and 3 sigma",
        [(f"{viz.NAV_V}.vector.{a}", f"err {a} [m/s]") for a in "xyz"]
        + [(f"{viz.NAV_V3}.vector.{a}", f"3 sigma {a} [m/s]") for a in "xyz"],
        "m/s",
    )
    cameras = [
        fl.ImagePanel(
            title=title,
            config=fl.ImageConfig(
                image_mode=fl.ImageModeConfig(
                    image_topic=image, image_schema_name="sensor_msgs/msg/Image", calibration_topic=info
                )
            ),
        )
        for title, image, info in (
            ("Crater camera (AbsNav, -z_B)", T_CRATER_IMAGE, T_CRATER_INFO),
            ("VO camera (RelNav, -x_B)", T_VO_IMAGE, T_VO_INFO),
        )
    ]
    log = fl.LogPanel(title="Events", config=fl.LogConfig(topic_to_render=viz.ROSOUT, show_name=True))
    plots = fl.TabContainer(
        selected_tab_index=0,
        tabs=[
            fl.TabItem(
                title="Flight",
                content=fl.SplitContainer(
                    direction="column",
                    items=[
                        fl.SplitItem(proportion=1, content=altitude),
                        fl.SplitItem(proportion=1, content=velocity),
                        fl.SplitItem(proportion=1, content=attitude),
                    ],
                ),
            ),
            fl.TabItem(
                title="Engines",
                content=fl.SplitContainer(
                    direction="column",
                    items=[fl.SplitItem(proportion=1, content=throttle), fl.SplitItem(proportion=1, content=thrust)],
                ),
            ),
            fl.TabItem(
                title="Navigation",
                content=fl.SplitContainer(
                    direction="column",
                    items=[fl.SplitItem(proportion=1, content=nav), fl.SplitItem(proportion=1, content=navv)],
                ),
            ),
            fl.TabItem(
                title="Cameras",
                content=fl.SplitContainer(
                    direction="column", items=[fl.SplitItem(proportion=1, content=c) for c in cameras]
                ),
            ),
        ],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(
                    proportion=3,
                    content=fl.SplitContainer(
                        direction="column",
                        items=[fl.SplitItem(proportion=3, content=three_d), fl.SplitItem(proportion=1, content=log)],
                    ),
                ),
                fl.SplitItem(proportion=2, content=plots),
            ],
        )
    )


def layout_json() -> str:
    """The layout file's text (pretty-printed JSON, a newline at the end)."""
    import json

    return json.dumps(json.loads(build().to_json()), indent=1, sort_keys=True) + "\n"


def main() -> int:
    os.makedirs(os.path.dirname(LAYOUT_PATH), exist_ok=True)
    with open(LAYOUT_PATH, "w") as fh:
        fh.write(layout_json())
    print(LAYOUT_PATH)
    return 0


if __name__ == "__main__":
    sys.exit(main())
