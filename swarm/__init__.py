"""swarm: distributed cooperative hunting (Yamaguchi 2003) over Eclipse Zenoh."""

__version__ = "0.1.0"
