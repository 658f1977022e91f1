from robot_agent.agent import main
from swarm.bus.process import exit_process

exit_process(main())
