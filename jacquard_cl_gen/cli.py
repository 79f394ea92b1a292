"""The ``jcl-gen`` command line.

Commands are thin: each lives in ``jacquard_cl_gen/commands/<verb>.py`` as a
click command named ``command``, parses its options, calls one library
function and prints. They are loaded lazily so that ``jcl-gen --help`` and the
data commands never import torch.
"""

import importlib
import os
import re
import signal
import sys
import traceback

# OpenCV logs decoder warnings (a malformed TIFF) to stderr, around our one-line errors; set before
# cv2 is imported, and inherited by worker processes. A user's own OPENCV_LOG_LEVEL wins.
os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")


def _import_threaded_libraries():
    """Import numpy and OpenCV with the stop signals blocked.

    Both start worker threads at import (OpenBLAS's, OpenCV's), and a thread keeps the signal
    mask of the thread that started it. Started with SIGINT, SIGTERM and SIGHUP blocked, they
    never take one of these, so a stop signal sent to the process always reaches the main
    thread. ``builder/pool.py`` relies on that while it starts the workers: it blocks them in the
    main thread and ignores them for a moment, and a signal taken by another thread then would
    be lost (the build would run to its end). A signal sent during the import is delivered
    when it ends.
    """
    from .signals import STOP_SIGNALS

    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        import cv2  # noqa: F401
        import numpy  # noqa: F401
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


_import_threaded_libraries()

import warnings  # noqa: E402

import click  # noqa: E402

from . import __version__  # noqa: E402
from .errors import JclError  # noqa: E402
from .progress import is_quiet, set_quiet  # noqa: E402

# verb -> (module, one-line help shown by `jcl-gen --help`)
COMMANDS = {
    "recipes": ("recipes", "List the shipped recipes and manifests; copy one out to edit."),
    "sample": ("sample", "Write a synthetic dataset in the exact Jacquard layout."),
    "build": ("build", "Build the benchmark from a recipe: HDF5 + manifest."),
    "verify": ("verify", "Check a build (and its sources) against a manifest."),
    "info": ("info", "Describe a build: tasks, splits, counts, classes, orders."),
    "preview": ("preview", "Draw a contact sheet: one row per task, grasps overlaid."),
    "score": ("score", "Score predictions from any framework against a build."),
    "train": ("train", "Train the reference GR-ConvNet with a continual-learning method."),
    "sweep": ("sweep", "Run every training run of Table 1 locally or on Slurm (submitit)."),
    "report": ("report", "Turn training results into Table 1 and Figure 6."),
    "predict": ("predict", "Run trained weights on a build: the predictions file score reads."),
    "weights": ("weights", "Import a state dict of the reference network as a weights file."),
    "record": ("record", "Turn predictions files of your own run into a result file for report."),
}


def _warning_line(message, category, filename, lineno, line=None) -> str:
    """A warning as the CLI prints it: one line ``jcl-gen: warning: ...``, without the Python
    source location and line (they say where in our code, not what in the input)."""
    text = " ".join(str(message).split())
    return f"jcl-gen: warning: {text}\n"


_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


def _one_line(text: str) -> str:
    """``text`` as one printable line: control characters (a newline in a file name the user
    gave) as escapes (``\\n``), undecodable bytes of a name as ``\\x..``; so an error stays
    one line and says exactly which name it means."""
    text = _CONTROL.sub(lambda found: repr(found.group())[1:-1], text)
    return text.encode("utf-8", "backslashreplace").decode("utf-8")


def _usage_line(exc: click.UsageError) -> str:
    """A click usage error in one line (click prints usage, a hint and the error on three)."""
    text = _one_line(exc.format_message()).rstrip(".")
    where = exc.ctx.command_path if exc.ctx is not None else "jcl-gen"
    return f"jcl-gen: error: {text} (see '{where} --help')"


class LazyGroup(click.Group):
    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        """click's ``main``, with usage errors and other click errors as one line, exit 2."""
        prog_name = prog_name or "jcl-gen"  # not "-c" or "__main__.py" when run as python -c / -m
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode, **extra)
        warnings.formatwarning = _warning_line
        try:
            value = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.UsageError as exc:
            click.echo(_usage_line(exc), err=True)
            sys.exit(exc.exit_code)
        except click.ClickException as exc:  # e.g. a file option click could not open
            click.echo(f"jcl-gen: error: {_one_line(exc.format_message())}", err=True)
            sys.exit(exc.exit_code)
        except click.Abort:  # Ctrl-C or end of input while click parsed or prompted
            click.echo("jcl-gen: interrupted", err=True)
            sys.exit(130)
        sys.exit(value if isinstance(value, int) else 0)

    def list_commands(self, ctx):
        return list(COMMANDS)

    def get_command(self, ctx, name):
        if name not in COMMANDS:
            return None
        module_name, short_help = COMMANDS[name]
        try:
            module = importlib.import_module(f"jacquard_cl_gen.commands.{module_name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"jacquard_cl_gen.commands.{module_name}":
                raise
            return None
        command = module.command
        command.short_help = command.short_help or short_help
        return command

    def invoke(self, ctx):
        quiet_before = is_quiet()  # the library's own setting comes back after the command
        try:
            return super().invoke(ctx)
        except JclError as exc:
            if ctx.obj and ctx.obj.get("debug"):
                traceback.print_exc()
            click.echo(f"jcl-gen: error: {_one_line(str(exc))}", err=True)
            sys.exit(2)
        except KeyboardInterrupt as exc:
            # a build stopped by SIGTERM/SIGHUP carries the signal: exit 128 + its number, as a shell does
            signum = getattr(exc, "signum", 2)
            click.echo("jcl-gen: interrupted" + (f" ({exc})" if signum != 2 else ""), err=True)
            sys.exit(128 + signum)
        finally:
            set_quiet(quiet_before)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="jcl-gen")
@click.option("-q", "--quiet", is_flag=True, help="No progress bars or status lines.")
@click.option("--debug", is_flag=True, help="Show the Python traceback of an error.")
@click.pass_context
def main(ctx, quiet, debug):
    """Build, load and score the Jacquard-CL continual grasp detection benchmark.

    Typical session (recipes and manifests shipped with jcl-gen go by name: jcl-gen recipes):

    \b
      jcl-gen build default --sample                 # synthetic demo sample, whole pipeline
      jcl-gen verify out/ --manifest jacquard-cl-sample   # same bytes as the published build
      jcl-gen preview out/ -o sheet.png              # look at the ten tasks
      jcl-gen train out/ --method replay --quick -o results/
      jcl-gen report results/ -o report/
    """
    ctx.ensure_object(dict)
    ctx.obj["debug"] = debug
    set_quiet(quiet)  # the CLI shows progress; library calls are quiet unless asked
