"""The project's error types: each is reported as one line ``error: ...`` with exit code 2."""


class Act2CommError(ValueError):
    """Bad input: an MDP, a file, a config value or a command-line argument."""


class ConfigError(Act2CommError):
    """A configuration that cannot define a valid run (checked before any training)."""
