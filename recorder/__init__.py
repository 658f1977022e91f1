"""The recorder: one OS process that writes everything a run publishes to one MCAP file.

- :mod:`recorder.writer`: the MCAP file (chunked, zstd, flushed often enough to survive SIGKILL).
- :mod:`recorder.scene_schema`: the JSON Schema of the ``foxglove.SceneUpdate`` we emit.
- :mod:`recorder.scene`: a ``foxglove.SceneUpdate`` from a WorldState (pure function).
- :mod:`recorder.recording`: what to write for each received sample (raw bytes, /scene, counts).
- :mod:`recorder.node`: the Zenoh edge, the main loop and ``main()``.
"""
