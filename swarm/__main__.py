"""``python -m swarm``: the ``swarm`` command."""

from swarm.entry import main

main()
