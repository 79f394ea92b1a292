"""User-facing errors.

Every error a user can cause (bad input files, bad recipes, mismatching
predictions) is raised as a :class:`JclError` whose message is one line
saying what is wrong and where (file, line, recipe key). The CLI prints that
line and exits non-zero; library users can catch the class.
"""


class JclError(Exception):
    """Base class of every error caused by the user's input."""


class SourceError(JclError):
    """A Jacquard release (or a file in it) cannot be read as expected."""


class RecipeError(JclError):
    """A recipe is invalid; the message names the file and the key."""


class BuildError(JclError):
    """A build cannot proceed (output exists, too few scenes, ...)."""


class VerifyError(JclError):
    """A build does not match its manifest."""


class ResultError(JclError):
    """A result file (the one ``jcl-gen report`` reads) cannot be read, written or combined."""


class PredictionError(JclError):
    """A predictions file does not match the build it is scored against."""


class JacquardWarning(UserWarning):
    """Something in the input was skipped; the message says what."""
