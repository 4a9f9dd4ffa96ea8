"""The error type of `fit/`: bad input that the caller should report, not a bug.

A `ValueError` subclass, so a notebook user can catch it like any bad argument. Its message names
the file and the field ("scene drape.toml: [sphere] radius must be > 0, got -1"); the `clothlab`
command prints it as one line and exits with code 2.
"""


class FitError(ValueError):
    """Bad input to `fit/`; the message names the file and field."""
