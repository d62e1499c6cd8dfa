"""The motion server: human model, IK, planner, sensors, motion, scene (pure) and the ZeroMQ service."""
