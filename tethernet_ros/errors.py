"""The package's error types: one root, a subclass per kind of failure."""


class TethernetError(Exception):
    """Root of every error tethernet_ros raises on purpose."""


class ConfigError(TethernetError):
    """A configuration value, file or override is invalid (names the key)."""


class InputError(TethernetError):
    """A command's argument, input file or environment variable is unusable (names it)."""


class RunStateError(TethernetError):
    """A launch, pause or command that does not fit the run's state; nothing changed."""


class ModelError(TethernetError):
    """The model cannot be built or stepped as asked (e.g. an unstable dt)."""


class DivergenceError(TethernetError):
    """The explicit integration blew up: non-finite state or runaway energy."""

    def __init__(self, message: str, *, time_s: float):
        super().__init__(message)
        self.time_s = time_s


class ConfigWarning(UserWarning):
    """A configuration that is valid but probably not what was meant (e.g. out of reach)."""
