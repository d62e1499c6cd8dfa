"""The motion server: planner, IK, sensors, live hands, motion, scene (pure), the service's
rules (``engine``) and its ZeroMQ shell (``service``); docs/server.md."""
