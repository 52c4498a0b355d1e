"""Adapters between robots and kgcop's control loop: :mod:`kgcop.adapters.ros2` (a ROS 2 node and its
ROS-free core). Like :mod:`kgcop.sim.runner` for the simulator, an adapter converts the robot's messages
into :class:`~kgcop.runtime.state.RobotState` / :class:`~kgcop.runtime.state.Perception`, ticks the loop
built by :func:`kgcop.assembly.assemble` and sends the command."""
