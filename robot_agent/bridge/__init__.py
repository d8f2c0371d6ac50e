"""A real NAO's body on the wire: the bridge between LoLA and the robot's agent, with the
safety layer that stands between the agent and the motors (`pursuit nao-bridge`).

It runs on the robot, so it imports only `messages`, numpy, msgpack, zenoh and the
standard library: no MuJoCo, pinocchio, OSQP or SciPy (a test checks). The agent that
drives it is the same program that drives a simulated NAO.

    lola_client   the socket end: the newest sensor packet in, one actuator packet out
    convert       LoLA ⇄ the wire (Proprioception, JointCommand, LEDs)
    safety        the safety layer, pure: ramps, watchdog, falls, clamps
    limits        the joints' ranges and speeds, from the robot's model file
    process       the loop and its Zenoh session

What each safety rule does, with its numbers and why, and how to run the bridge on a robot
for the first time: robot_agent/bridge/README.md.
"""
