"""The gateway's own errors (a setting a user must fix is :class:`railobs.config.ConfigError`)."""


class StartError(RuntimeError):
    """A setting that passed its checks failed at start-up (a Zenoh endpoint in use, say):
    a named error with exit status 2, like a bad setting."""
