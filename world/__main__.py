from swarm.bus.process import exit_process
from world.node import main

exit_process(main())
