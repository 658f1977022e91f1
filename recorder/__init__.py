"""The recorder: one OS process that writes everything a run publishes to one MCAP file.

- :mod:`swarm.logs.writer`: the MCAP file (chunked, zstd, flushed often enough to survive SIGKILL).
- the Foxglove scene it writes is built by :mod:`swarm.foxglove.scene` (shared with the live view).
- :mod:`recorder.recording`: what to write for each received sample (raw bytes, /scene, counts).
- :mod:`recorder.node`: the Zenoh edge, the main loop and ``main()``.
"""
