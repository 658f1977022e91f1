from recorder.node import main
from swarm.bus.process import exit_process

exit_process(main())
