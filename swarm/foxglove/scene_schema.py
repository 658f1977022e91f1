"""The JSON Schema of the ``foxglove.SceneUpdate`` messages on ``/scene``.

Written from Foxglove's documented field names; it describes exactly what
:func:`swarm.foxglove.scene.scene_update` emits (every field present, empty arrays for the primitive
kinds we do not use), so Foxglove can list the fields and other tools can validate a message.
"""

from __future__ import annotations

import json

from swarm.foxglove import jsonschema as js
from swarm.foxglove.jsonschema import Schema

SCHEMA_NAME = "foxglove.SceneUpdate"
SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"

LINE_STRIP, LINE_LOOP, LINE_LIST = 0, 1, 2
DELETE_MATCHING_ID, DELETE_ALL = 0, 1


def _object(title: str, description: str, properties: dict[str, Schema]) -> Schema:
    """A Foxglove type: every listed property required and nothing else allowed."""
    return js.object_(description, properties, title=title, additional=False)


def _time(title: str, description: str) -> Schema:
    return _object(
        title,
        description,
        {
            "sec": js.integer("whole seconds", minimum=0),
            "nsec": js.integer("nanoseconds past sec", minimum=0, maximum=999_999_999),
        },
    )


def _xyz(title: str, description: str, unit: str) -> Schema:
    return _object(title, description, {axis: js.number(f"{axis} ({unit})") for axis in "xyz"})


_QUATERNION = _object(
    "foxglove.Quaternion",
    "orientation as a unit quaternion",
    {c: js.number(f"{c} component") for c in "xyzw"},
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
    {c: js.number(c, 0.0, 1.0) for c in "rgba"},
)
_SIZE = _xyz("foxglove.Vector3", "size along each axis", "m")
_POINT = _xyz("foxglove.Point3", "a point", "m")
_INDEX = js.integer("index into points", minimum=0)

_ARROW = _object(
    "foxglove.ArrowPrimitive",
    "an arrow along +x of its pose",
    {
        "pose": _POSE,
        "shaft_length": js.number("shaft length (m)", 0.0),
        "shaft_diameter": js.number("shaft diameter (m)", 0.0),
        "head_length": js.number("head length (m)", 0.0),
        "head_diameter": js.number("head diameter (m)", 0.0),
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
        "bottom_scale": js.number("radius scale at min z", 0.0),
        "top_scale": js.number("radius scale at max z", 0.0),
        "color": _COLOR,
    },
)
_LINE = _object(
    "foxglove.LinePrimitive",
    "points joined by line segments",
    {
        "type": js.integer(
            "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST", enum=[LINE_STRIP, LINE_LOOP, LINE_LIST]
        ),
        "pose": _POSE,
        "thickness": js.number("line thickness (m, or pixels if scale_invariant)", 0.0),
        "scale_invariant": js.boolean("thickness in screen pixels (true) or metres (false)"),
        "points": js.array("the points, in the pose's frame", _POINT),
        "color": _COLOR,
        "colors": js.array("per-point colours (empty: use color)", _COLOR),
        "indices": js.array("indices into points (empty: all points in order)", _INDEX),
    },
)
_TRIANGLES = _object(
    "foxglove.TriangleListPrimitive",
    "a triangle list (not emitted)",
    {
        "pose": _POSE,
        "points": js.array("vertices, three per triangle", _POINT),
        "color": _COLOR,
        "colors": js.array("per-vertex colours", _COLOR),
        "indices": js.array("indices into points", _INDEX),
    },
)
_TEXT = _object(
    "foxglove.TextPrimitive",
    "a text label",
    {
        "pose": _POSE,
        "billboard": js.boolean("always face the camera"),
        "font_size": js.number("font size (m, or pixels if scale_invariant)", 0.0),
        "scale_invariant": js.boolean("font_size in screen pixels (true) or metres (false)"),
        "color": _COLOR,
        "text": js.string("the text"),
    },
)
_MODEL = _object(
    "foxglove.ModelPrimitive",
    "a 3D model (not emitted)",
    {
        "pose": _POSE,
        "scale": _SIZE,
        "color": _COLOR,
        "override_color": js.boolean("use color instead of the model's"),
        "url": js.string("model URL"),
        "media_type": js.string("model media type"),
        "data": js.string("embedded model, base64"),
    },
)
_KEY_VALUE = _object(
    "foxglove.KeyValuePair",
    "one metadata entry",
    {"key": js.string("key"), "value": js.string("value")},
)

_ENTITY = _object(
    "foxglove.SceneEntity",
    "one thing in the scene, replaced by id",
    {
        "timestamp": _time("time", "simulated time t_s of the world state"),
        "frame_id": js.string("frame of reference (always 'world', the static frame)"),
        "id": js.string("stable identifier: robot/<i>, chain, target, obstacle/<k>"),
        "lifetime": _time("duration", "zero: visible until replaced"),
        "frame_locked": js.boolean("follow frame_id as it moves"),
        "metadata": js.array("extra key/value pairs shown by Foxglove", _KEY_VALUE),
        "arrows": js.array("arrow primitives", _ARROW),
        "cubes": js.array("cube primitives", _CUBE),
        "spheres": js.array("sphere primitives", _SPHERE),
        "cylinders": js.array("cylinder primitives", _CYLINDER),
        "lines": js.array("line primitives", _LINE),
        "triangles": js.array("triangle list primitives", _TRIANGLES),
        "texts": js.array("text primitives", _TEXT),
        "models": js.array("model primitives", _MODEL),
    },
)
_DELETION = _object(
    "foxglove.SceneEntityDeletion",
    "removes entities (not emitted)",
    {
        "timestamp": _time("time", "entities older than this are deleted"),
        "type": js.integer("0 MATCHING_ID, 1 ALL", enum=[DELETE_MATCHING_ID, DELETE_ALL]),
        "id": js.string("id to delete when type is MATCHING_ID"),
    },
)

SCENE_UPDATE_SCHEMA: Schema = js.document(
    js.DRAFT_07,
    _object(
        SCHEMA_NAME,
        "the swarm's ground truth as a Foxglove 3D scene",
        {
            "deletions": js.array("entities to delete", _DELETION),
            "entities": js.array("entities to add or replace", _ENTITY),
        },
    ),
)


def schema_bytes() -> bytes:
    """The schema as the MCAP Schema record's data."""
    return json.dumps(SCENE_UPDATE_SCHEMA, separators=(",", ":")).encode()
