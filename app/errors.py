"""User-facing errors: one line, exit code 2, no traceback.

Each library has its own error type (`sim.errors.SimError`, `render.errors.RenderError`,
`fit.errors.FitError`, all `ValueError` subclasses); the app raises `UserError` for its own input
(command line, scripts, output places). `INPUT_ERRORS` is what `app.commands.cli.main` turns into one line.
"""
from clothlab.fit.errors import FitError
from clothlab.render.errors import RenderError
from clothlab.sim.errors import SimError


class UserError(ValueError):
    """Bad input from the user (arguments, files, configs).

    The message must say what was wrong and what to do, naming the file or field.
    `app.commands.cli.main` prints it as one line and exits with code 2.
    """

    exit_code = 2


INPUT_ERRORS = (UserError, SimError, RenderError, FitError)
