"""The server package's one root exception, and the errors a request can raise through it.

    ServerError                  the server's own root
    ├── IKError                  server/ik.py
    ├── MotionError              server/motion.py
    ├── DecisionError, StrategyError, GraspQualityError   server/grasp/
    ├── SensorError              server/sensors/closing.py
    ├── GloveMappingError        server/live/mapping.py
    ├── SceneError (code)        server/scene/actors.py
    ├── ScenarioError            server/scenario/file.py
    ├── SnapshotError            server/snapshot.py
    └── ServiceError (code)      server/service.py

A request can also fail on a floor below: a command that does not parse
(:class:`~prehension.protocol.errors.CommandError`), a model that cannot be built
(:class:`~prehension.kinematics.errors.ModelError`), an object that cannot be made
(:class:`~prehension.objects.errors.ObjectError`). :data:`REQUEST_ERRORS` names them
all, for the places that turn a broken request into an error reply or event.
"""

from __future__ import annotations

from prehension.kinematics.errors import KinematicsError
from prehension.objects.errors import ObjectError
from prehension.protocol.errors import ProtocolError


class ServerError(Exception):
    """Root of every error the server package raises on a broken contract."""


#: Every error of a broken contract a request can raise through the server.
REQUEST_ERRORS: tuple[type[Exception], ...] = (ServerError, ProtocolError, KinematicsError, ObjectError)
