"""Every error class of the package, in one place.

Every error a user can cause (bad input files, bad recipes, mismatching
predictions, a bad option or argument) is raised as a :class:`JclError` whose
message is one line saying what is wrong and where (file, line, recipe key,
argument). The CLI prints that line and exits non-zero; library users can
catch the class, or one of its subclasses below.

The hierarchy (documented in ``docs/architecture.md``, "Errors")::

    JclError
    ├── SourceError        a Jacquard release cannot be read          (build)
    ├── RecipeError        a recipe is invalid                        (build)
    ├── BuildError         a build cannot proceed                     (build, sample)
    ├── VerifyError        a build does not match its manifest        (verify, info, preview)
    ├── LoadError          a build file cannot be read                (data.load, score, train)
    │   └── OrderError     a task order that is none of the build's
    ├── PredictionError    predictions do not match the build         (score)
    ├── ResultError        a result file cannot be read or written    (report, record, train)
    ├── ScoresWriteError   the scores JSON cannot be written          (score)
    ├── RecorderError      the recorder is used wrongly               (record, Recorder)
    ├── TrainError         a training run cannot start or resume      (train, sweep, predict)
    ├── ResourceError      no shipped recipe or manifest of that name (recipes, build, verify)
    └── ArgumentError      a library function got an invalid value    (also a ValueError)

    RemoteTraceback        a build worker's traceback, attached as the cause of its error
    JacquardWarning        a warning: something in the input was skipped

Modules that defined a class before keep it importable under the old name
(``jacquard_cl_gen.train.config.TrainError``, ``jacquard_cl_gen.data.LoadError``,
...): they import it from here.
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


class LoadError(JclError):
    """A build file cannot be read as a Jacquard-CL build (or the task/split does not exist)."""


class BuildFileError(LoadError):
    """A build file whose layout or contents ``buildfile`` refuses (one line naming the object).

    A :class:`LoadError`, as the loaders show it; a caller that shows another class
    (``verify``: :class:`VerifyError`) converts it at its boundary with
    ``buildfile.errors_as(VerifyError)``, the message unchanged."""


class OrderError(LoadError):
    """A task order that is none of the build's: an index out of range, an unknown or repeated
    task id, a cut longer than the order. One class for every door that takes an order."""


class ResultError(JclError):
    """A result file (the one ``jcl-gen report`` reads) cannot be read, written or combined."""


class PredictionError(JclError):
    """A predictions file does not match the build it is scored against."""


class ScoresWriteError(JclError):
    """The scores JSON cannot be written (full disk, no permission, a folder in the way)."""


class RecorderError(JclError):
    """A recorder used out of turn, a predict callable's output of the wrong shape, a bad option."""


class TrainError(JclError):
    """A training run cannot start or resume (bad option, missing torch, config mismatch)."""


class ResourceError(JclError):
    """A name that names no shipped recipe or manifest."""


class ArgumentError(JclError, ValueError):
    """A library function got a value it cannot take: a shape, a range, an option word, a name.

    Also a :class:`ValueError`, which these checks raised before, so ``except ValueError``
    callers keep working.
    """


class RemoteTraceback(Exception):
    """The traceback of an exception raised in a build worker (shown as its cause with ``--debug``).

    Not a :class:`JclError`: it is never raised on its own, only attached as the ``__cause__``
    of the error the worker raised, so that ``--debug`` shows where in the worker it happened.
    """


class JacquardWarning(UserWarning):
    """Something in the input was skipped; the message says what."""
