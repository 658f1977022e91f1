"""Example control laws, each a plug-in of the interface in swarm/protocol/controller.py."""
