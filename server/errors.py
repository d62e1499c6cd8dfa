"""The server package's one root exception, and the errors a request can raise through it.

    ServerError                  the server's own root
    ├── IKError                  server/ik.py
    ├── MotionError              server/motion.py
    ├── DecisionError, StrategyError, GraspQualityError   server/grasp/
    ├── SensorError              server/sensors/closing.py
    ├── GloveMappingError        server/live/mapping.py
    ├── ScenarioError            server/scenario/file.py
    ├── SnapshotError            server/snapshot.py
    └── RequestError (code, message)   a request refused, or a service that cannot start
        ├── SceneError           server/scene/actors.py: the scene cannot carry out a command
        └── ServiceError         here: a bad glove endpoint or scenario text, a refused bind

``RequestError.code`` is the error reply's code (docs/commands.md: ``bad_request``,
``unknown_actor``, ...), as :class:`~prehension.protocol.errors.CommandError`'s (a
command that does not parse) is: the service turns both into a reply with
``to_error()``, nothing else.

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


class RequestError(ServerError):
    """A request the server refuses: ``code`` for the error reply (docs/commands.md),
    ``message`` for people (names the command and field when there is one)."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code
        self.message = message

    def to_error(self) -> dict[str, str]:
        """The reply's ``error`` map: ``{"code": ..., "message": ...}``."""
        return {"code": self.code, "message": self.message}


class ServiceError(RequestError):
    """The service refuses a configuration or a service command: a glove endpoint it
    cannot connect, a scenario text that does not parse (``bad_request``), an endpoint
    it cannot bind or a snapshot it cannot write (``bad_config``: never a reply, the
    server does not start)."""
