"""The exit statuses of every railobs command."""

EXIT_OK = 0
EXIT_FAILED = 1
"""The command ran and what it checked did not hold (a health check with no answer)."""
EXIT_BAD_INPUT = 2
"""A file, an argument or a configuration the user must fix; the message names it."""
