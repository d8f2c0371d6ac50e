"""The robot's brain. The control core (params, velocity, footsteps, ismpc, timeline,
swing, kinematics, estimator) is pure: numpy and dataclasses in and out, no I/O."""
