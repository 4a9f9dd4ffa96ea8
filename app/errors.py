"""User-facing errors: one line, exit code 2, no traceback."""


class UserError(Exception):
    """Bad input from the user (arguments, files, configs).

    The message must say what was wrong and what to do, naming the file or field.
    `app.cli.main` prints it as one line and exits with code 2.
    """

    exit_code = 2
