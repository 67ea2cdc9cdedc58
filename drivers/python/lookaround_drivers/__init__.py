"""Drivers that publish our LCM types from a robot's own hardware, as the simulator publishes them:
``can_odometry`` (wheel odometry from CAN encoder frames) and ``sim_can`` (the simulator's motion as those
frames, to test it end to end). The pure rules are in ``wheel_odometry``."""
