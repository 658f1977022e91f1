"""The Foxglove layout of a run of n robots; docs/foxglove-layout.json is fig7's (n = 8).

Written in the format Foxglove's "Import layout from file" reads (``configById`` + the
``layout`` tree of panel ids): a 3D panel of ``/scene`` and ``/tf`` in frame ``world``, two
Plot panels (every robot's distance to TARGET and |v~| from ``/robot/<i>/plot``) and a Log
panel of ``/log``. The topics are the recording's stable names, so the layout fits every run
(and the live server) with up to ``n`` robots. The recorder writes the one for its run's n
beside the recording (:func:`write_layout`: ``RUN.layout.json`` beside ``RUN.mcap``), and
``swarm export`` beside its output.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

from swarm.foxglove.scene import FRAME_ID
from swarm.logs.names import LOG_TOPIC, SCENE_TOPIC, TF_TOPIC, plot_topic

LAYOUT_ROBOTS = 8
"""Robots the shipped layout plots (fig7's troop); a larger run's others are not plotted."""
THREE_D, DISTANCE, SPEED, LOG = "3D!swarm", "Plot!distance", "Plot!speed", "RosOut!log"

Json = dict[str, Any]


def _plot(title: str, field: str, n: int) -> Json:
    return {
        "title": title,
        "paths": [
            {
                "value": f"{plot_topic(i)}.{field}",
                "enabled": True,
                "timestampMethod": "receiveTime",
                "label": f"R{i}",
            }
            for i in range(1, n + 1)
        ],
        "showLegend": True,
        "legendDisplay": "floating",
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "isSynced": True,
        "xAxisVal": "timestamp",
    }


def layout(n: int = LAYOUT_ROBOTS) -> Json:
    """The layout for a run of ``n`` robots."""
    return {
        "configById": {
            THREE_D: {
                "followTf": FRAME_ID,
                "followMode": "follow-pose",
                "scene": {"transforms": {"showLabel": True}},
                "topics": {SCENE_TOPIC: {"visible": True}, TF_TOPIC: {"visible": True}},
                "layers": {"grid": {"visible": True, "layerId": "foxglove.Grid", "size": 10}},
                "cameraState": {"perspective": False, "distance": 8.0, "targetOffset": [0, 0, 0]},
            },
            DISTANCE: _plot("distance to TARGET (m)", "distance_to_target_m", n),
            SPEED: _plot("|v~| (m/s)", "v_desired_mps", n),
            LOG: {"searchTerms": [], "minLogLevel": 1, "topicToRender": LOG_TOPIC},
        },
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": {
            "direction": "row",
            "first": THREE_D,
            "second": {
                "direction": "column",
                "first": {"direction": "column", "first": DISTANCE, "second": SPEED},
                "second": LOG,
                "splitPercentage": 66,
            },
            "splitPercentage": 55,
        },
    }


def layout_json(n: int = LAYOUT_ROBOTS) -> str:
    """:func:`layout` as the text of docs/foxglove-layout.json."""
    return json.dumps(layout(n), indent=2) + "\n"


def layout_topics(config: Json) -> set[str]:
    """Every topic a layout names: the 3D panel's topics, plot paths' topics, the log's."""
    topics: set[str] = set()
    for panel in config["configById"].values():
        topics.update(panel.get("topics", {}))
        topics.update(path["value"].split(".", 1)[0] for path in panel.get("paths", []))
        if "topicToRender" in panel:
            topics.add(panel["topicToRender"])
    return topics


LAYOUT_SUFFIX = ".layout.json"
_PART = re.compile(r"\.part[0-9]+$")


def layout_path(recording: Path) -> Path:
    """Where the layout of a recording goes: ``run.mcap`` -> ``run.layout.json``; the parts a
    restarted recorder writes (``run.part2.mcap``) share their run's."""
    return recording.with_name(_PART.sub("", recording.stem) + LAYOUT_SUFFIX)


def write_layout(recording: Path, n: int) -> Path:
    """Write the layout for ``n`` robots beside ``recording`` (whole or not at all); its path.
    Raises OSError if it cannot be written."""
    path = layout_path(recording)
    partial = path.with_name(path.name + ".partial")
    partial.write_text(layout_json(n), encoding="utf-8")
    os.replace(partial, path)
    return path
