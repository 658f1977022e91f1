"""The JSON Schema of the ``foxglove.SceneUpdate`` messages on ``/scene``.

Written from Foxglove's documented field names; it describes exactly what
:func:`swarm.foxglove.scene.scene_update` emits (every field present, empty arrays for the primitive
kinds we do not use), so Foxglove can list the fields and other tools can validate a message.
"""

from __future__ import annotations

import json
from typing import Any

SCHEMA_NAME = "foxglove.SceneUpdate"
SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"

LINE_STRIP, LINE_LOOP, LINE_LIST = 0, 1, 2
DELETE_MATCHING_ID, DELETE_ALL = 0, 1

Schema = dict[str, Any]


def _object(title: str, description: str, properties: dict[str, Schema]) -> Schema:
    """An object with every listed property required and nothing else allowed."""
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": list(properties),
        "additionalProperties": False,
    }


def _number(description: str, minimum: float | None = None, maximum: float | None = None) -> Schema:
    out: Schema = {"type": "number", "description": description}
    if minimum is not None:
        out["minimum"] = minimum
    if maximum is not None:
        out["maximum"] = maximum
    return out


def _array(items: Schema, description: str) -> Schema:
    return {"type": "array", "items": items, "description": description}


def _boolean(description: str) -> Schema:
    return {"type": "boolean", "description": description}


def _string(description: str) -> Schema:
    return {"type": "string", "description": description}


def _time(title: str, description: str) -> Schema:
    return _object(
        title,
        description,
        {
            "sec": {"type": "integer", "minimum": 0, "description": "whole seconds"},
            "nsec": {
                "type": "integer",
                "minimum": 0,
                "maximum": 999_999_999,
                "description": "nanoseconds past sec",
            },
        },
    )


def _xyz(title: str, description: str, unit: str) -> Schema:
    return _object(title, description, {axis: _number(f"{axis} ({unit})") for axis in "xyz"})


_QUATERNION = _object(
    "foxglove.Quaternion",
    "orientation as a unit quaternion",
    {c: _number(f"{c} component") for c in "xyzw"},
)
_POSE = _object(
    "foxglove.Pose",
    "position and orientation in frame_id",
    {
        "position": _xyz("foxglove.Vector3", "position", "m"),
        "orientation": _QUATERNION,
    },
)
_COLOR = _object(
    "foxglove.Color",
    "RGBA colour, each component in [0, 1]",
    {c: _number(c, 0.0, 1.0) for c in "rgba"},
)
_SIZE = _xyz("foxglove.Vector3", "size along each axis", "m")
_POINT = _xyz("foxglove.Point3", "a point", "m")
_INDEX = {"type": "integer", "minimum": 0, "description": "index into points"}

_ARROW = _object(
    "foxglove.ArrowPrimitive",
    "an arrow along +x of its pose",
    {
        "pose": _POSE,
        "shaft_length": _number("shaft length (m)", 0.0),
        "shaft_diameter": _number("shaft diameter (m)", 0.0),
        "head_length": _number("head length (m)", 0.0),
        "head_diameter": _number("head diameter (m)", 0.0),
        "color": _COLOR,
    },
)
_CUBE = _object(
    "foxglove.CubePrimitive",
    "a box centred on its pose",
    {"pose": _POSE, "size": _SIZE, "color": _COLOR},
)
_SPHERE = _object(
    "foxglove.SpherePrimitive",
    "an ellipsoid centred on its pose",
    {"pose": _POSE, "size": _SIZE, "color": _COLOR},
)
_CYLINDER = _object(
    "foxglove.CylinderPrimitive",
    "a cylinder centred on its pose, flat faces perpendicular to z",
    {
        "pose": _POSE,
        "size": _SIZE,
        "bottom_scale": _number("radius scale at min z", 0.0),
        "top_scale": _number("radius scale at max z", 0.0),
        "color": _COLOR,
    },
)
_LINE = _object(
    "foxglove.LinePrimitive",
    "points joined by line segments",
    {
        "type": {
            "type": "integer",
            "enum": [LINE_STRIP, LINE_LOOP, LINE_LIST],
            "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST",
        },
        "pose": _POSE,
        "thickness": _number("line thickness (m, or pixels if scale_invariant)", 0.0),
        "scale_invariant": _boolean("thickness in screen pixels (true) or metres (false)"),
        "points": _array(_POINT, "the points, in the pose's frame"),
        "color": _COLOR,
        "colors": _array(_COLOR, "per-point colours (empty: use color)"),
        "indices": _array(_INDEX, "indices into points (empty: all points in order)"),
    },
)
_TRIANGLES = _object(
    "foxglove.TriangleListPrimitive",
    "a triangle list (not emitted)",
    {
        "pose": _POSE,
        "points": _array(_POINT, "vertices, three per triangle"),
        "color": _COLOR,
        "colors": _array(_COLOR, "per-vertex colours"),
        "indices": _array(_INDEX, "indices into points"),
    },
)
_TEXT = _object(
    "foxglove.TextPrimitive",
    "a text label",
    {
        "pose": _POSE,
        "billboard": _boolean("always face the camera"),
        "font_size": _number("font size (m, or pixels if scale_invariant)", 0.0),
        "scale_invariant": _boolean("font_size in screen pixels (true) or metres (false)"),
        "color": _COLOR,
        "text": _string("the text"),
    },
)
_MODEL = _object(
    "foxglove.ModelPrimitive",
    "a 3D model (not emitted)",
    {
        "pose": _POSE,
        "scale": _SIZE,
        "color": _COLOR,
        "override_color": _boolean("use color instead of the model's"),
        "url": _string("model URL"),
        "media_type": _string("model media type"),
        "data": _string("embedded model, base64"),
    },
)
_KEY_VALUE = _object(
    "foxglove.KeyValuePair",
    "one metadata entry",
    {"key": _string("key"), "value": _string("value")},
)

_ENTITY = _object(
    "foxglove.SceneEntity",
    "one thing in the scene, replaced by id",
    {
        "timestamp": _time("time", "simulated time t_s of the world state"),
        "frame_id": _string("frame of reference (always 'world', the static frame)"),
        "id": _string("stable identifier: robot/<i>, chain, target, obstacle/<k>"),
        "lifetime": _time("duration", "zero: visible until replaced"),
        "frame_locked": _boolean("follow frame_id as it moves"),
        "metadata": _array(_KEY_VALUE, "extra key/value pairs shown by Foxglove"),
        "arrows": _array(_ARROW, "arrow primitives"),
        "cubes": _array(_CUBE, "cube primitives"),
        "spheres": _array(_SPHERE, "sphere primitives"),
        "cylinders": _array(_CYLINDER, "cylinder primitives"),
        "lines": _array(_LINE, "line primitives"),
        "triangles": _array(_TRIANGLES, "triangle list primitives"),
        "texts": _array(_TEXT, "text primitives"),
        "models": _array(_MODEL, "model primitives"),
    },
)
_DELETION = _object(
    "foxglove.SceneEntityDeletion",
    "removes entities (not emitted)",
    {
        "timestamp": _time("time", "entities older than this are deleted"),
        "type": {
            "type": "integer",
            "enum": [DELETE_MATCHING_ID, DELETE_ALL],
            "description": "0 MATCHING_ID, 1 ALL",
        },
        "id": _string("id to delete when type is MATCHING_ID"),
    },
)

SCENE_UPDATE_SCHEMA: Schema = {
    "$schema": "http://json-schema.org/draft-07/schema#",
    **_object(
        SCHEMA_NAME,
        "the swarm's ground truth as a Foxglove 3D scene",
        {
            "deletions": _array(_DELETION, "entities to delete"),
            "entities": _array(_ENTITY, "entities to add or replace"),
        },
    ),
}


def schema_bytes() -> bytes:
    """The schema as the MCAP Schema record's data."""
    return json.dumps(SCENE_UPDATE_SCHEMA, separators=(",", ":")).encode()
