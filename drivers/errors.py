"""One exceptions module: initialisation errors are fatal at configure time, operation
errors are handled per cycle, and a rejected frame is data (counted), not an exception."""


class HilError(Exception):
    """Base of every error this project raises on purpose."""


class ConfigError(HilError):
    """A configuration value is missing, unknown or out of range (fatal at configure)."""

    def __init__(self, key: str, value, allowed: str):
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(f"config key '{key}' = {value!r}: expected {allowed}")

    def __reduce__(self):
        # rebuilt from its three parts: the default (the formatted message as the only argument)
        # fails in __init__, and a refusal raised in a worker process then broke the whole pool
        return (ConfigError, (self.key, self.value, self.allowed))


class BusInitError(HilError):
    """The bus could not be opened (fatal at start-up)."""


class BusOperationError(HilError):
    """A send or receive failed on an open bus (handled per cycle)."""
