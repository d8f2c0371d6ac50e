"""Bodies: what an agent reads its robot's proprioception from and sends its commands to.

    body.read(timeout)  -> the newest sensors message since the last read, or None
    body.send(command)  -> one command for the tick just read

`SimulatedBody` speaks to the world process over Zenoh (`sensors/<robot>`,
`command/<robot>`); `DirectBody` to a world in the same process (deploy.inprocess); a
NAO's LoLA body is for later. A body validates everything it reads:
a malformed payload is counted (`messages.runtime.DropCounter`) and skipped, never raised
into the loop.
"""

from robot_agent.bodies.base import Body
from robot_agent.bodies.direct import DirectBody
from robot_agent.bodies.simulated import SimulatedBody

__all__ = ["Body", "DirectBody", "SimulatedBody"]
