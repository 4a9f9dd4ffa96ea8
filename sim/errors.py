"""The error type of `sim/`: bad input that the caller should report, not a bug.

A `ValueError` subclass, so a notebook user can catch it like any bad argument. Its message names
the file and the field ("scene drape.toml: [sphere] radius must be > 0, got -1"); the `clothlab`
command prints it as one line and exits with code 2.
"""


class SimError(ValueError):
    """Bad input to `sim/`; the message names the file and field."""
