"""Shared command-line helpers: the exit codes, :func:`run_command` (one line on stderr for every failure,
SIGINT and SIGTERM included), an argument parser whose errors are one line (exit code 2) and whose --help
shows the defaults, and the argument types every command shares (--seed, output paths).

Exit codes of every command (``EXIT_CODES``, printed in each --help):

====  =======================================================================================
0     success
1     the flight failed (fly.py: diverged or crashed, its outputs say when and why); crosscheck.py: a case failed
2     bad input: one line naming the value and what was expected; checked before any work, nothing written
3     the outputs could not be written (a full disk, a folder made read-only during the run, no OpenGL
      for the video, a worker process that died): one line; the set on disk is the earlier run's, untouched, or (fly.py, compare.py
      when only the video failed) the new set without the video, its summary saying why
130   interrupted by SIGINT (Ctrl-C); 143 by SIGTERM: one line; nothing half-written, no worker left
      behind; tune.py's checkpoint holds the last completed generation (rerun with --resume)
====  =======================================================================================
"""
from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
from collections.abc import Callable

from mjquad.errors import InputError, MjquadError, check_seed

EXIT_OK, EXIT_FAILED, EXIT_INPUT, EXIT_OUTPUT = 0, 1, 2, 3
EXIT_SIGNAL: dict[int, int] = {signal.SIGINT: 130, signal.SIGTERM: 143}

EXIT_CODES = ("exit codes: 0 success; 1 the flight (or a cross-check case) failed; 2 bad input (nothing "
              "written); 3 the outputs could not be written (disk full, folder made read-only, no OpenGL "
              "for the video, a worker process died); 130 SIGINT, 143 SIGTERM (nothing half-written, no worker left running). "
              "Every failure is one line on stderr.")


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread as Ctrl-C raises KeyboardInterrupt, so that the same cleanup runs
    (staged outputs removed, workers stopped, the GA checkpoint kept)."""


class Interrupted(KeyboardInterrupt):
    """An interruption with the command's own one-line message (e.g. tune.py's resume hint)."""


_received: list[int] = []
#: the process run_command installed _on_signal in (a forked worker inherits the handler until it sets its own)
_owner: list[int] = []


def _on_signal(signum, frame):
    if _owner and os.getpid() != _owner[0]:
        # A child forked before it set its own handlers (a pool worker in its initializer): SIGTERM ends it at
        # once, as the default does (no exception, no traceback); Ctrl-C is the parent's to handle.
        if signum == signal.SIGTERM:
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
        return
    first = not _received
    _received.append(signum)
    if first:   # later signals only wait for the cleanup the first one started
        raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _unraisable(args) -> None:
    """sys.unraisablehook while a command runs: the interruption _on_signal raised inside a finalizer (a
    ``__del__`` that the signal came in, e.g. llvmlite's while numba compiles) is swallowed by Python; it is
    not printed (no traceback: the command still ends in one line, at its next :func:`raise_if_signalled`).
    Anything else goes to Python's own hook."""
    if _received and isinstance(args.exc_value, KeyboardInterrupt):
        return
    sys.__unraisablehook__(args)


#: MUJOCO_GL values MuJoCo accepts (mujoco/rendering/classic/gl_context.py; others make its import fail).
GL_VALUES = {"linux": ("glx", "egl", "osmesa"), "win32": ("wgl",), "darwin": ("cgl",)}
GL_COMMON = ("disable", "disabled", "off", "false", "0", "enable", "enabled", "on", "true", "1", "glfw", "")


def _gl_valid(gl: str) -> bool:
    platform = next((k for k in GL_VALUES if sys.platform.startswith(k)), "")
    return gl.lower().strip() in GL_COMMON + GL_VALUES.get(platform, ())


#: A MUJOCO_GL that MuJoCo would refuse at import, set aside when mjquad.apps was imported (see below).
_BAD_GL: str | None = None


def set_aside_bad_gl() -> None:
    """Called when mjquad.apps is imported, before any command imports MuJoCo: an unknown MUJOCO_GL makes
    ``import mujoco`` raise, a traceback before any command could check it. It is replaced by "disable"
    (MuJoCo then imports) and refused by :func:`check_gl_env` when the command starts (exit 2)."""
    global _BAD_GL
    gl = os.environ.get("MUJOCO_GL")
    if gl is not None and not _gl_valid(gl) and "mujoco" not in sys.modules:
        _BAD_GL = gl
        os.environ["MUJOCO_GL"] = "disable"


def signal_received() -> int | None:
    """The first SIGINT or SIGTERM received while run_command runs (None: none)."""
    return _received[0] if _received else None


def raise_if_signalled() -> None:
    """Raise the interruption again if a signal came and a library swallowed its exception (e.g. the video
    encoder, whose ffmpeg died of the same Ctrl-C, reports a broken pipe instead): call before a commit."""
    if _received:
        raise Terminated() if _received[0] == signal.SIGTERM else KeyboardInterrupt()


def check_gl_env() -> None:
    """MUJOCO_GL, checked as a command starts: InputError for a value MuJoCo does not know."""
    gl = _BAD_GL if _BAD_GL is not None else os.environ.get("MUJOCO_GL")
    if gl is not None and not _gl_valid(gl):
        raise InputError(f"MUJOCO_GL={gl!r} is not an OpenGL backend MuJoCo knows; use egl (headless), "
                         "osmesa (software) or glfw (a display), or leave it unset")


_active: list[str] = []


#: The program name a command's parsers take while :func:`launch` runs it under another name ("mjquad fly").
_prog: list[str] = []


def launch(command: str, argv: list[str] | None = None, prog: str | None = None) -> int:
    """What scripts/<command>.py runs: the signal handlers first, then the import of mjquad.apps.<command>
    (about a second: MuJoCo, numba) and its main(argv), so that Ctrl-C during the import is one line too.
    ``prog`` (default "<command>.py") names the program in its --help and its one-line errors."""
    import importlib
    prog = prog or f"{command}.py"
    _prog.append(prog)
    try:
        return run_command(prog, lambda: importlib.import_module(f"mjquad.apps.{command}").main(argv))
    finally:
        _prog.pop()


def run_command(prog: str, body: Callable[[], int]) -> int:
    """Run a command's body under the exit-code contract (module docstring): InputError -> 2, OutputError
    and render failures -> 3, SIGINT -> 130, SIGTERM -> 143, each one line on stderr and no traceback.
    Nested calls (launch -> a command's main) run the body under the outer one."""
    if _active:
        return body()
    _active.append(prog)
    out = sys.stdout
    sys.stdout = _PipeSafe(out)       # `cmd | head -1`: the run goes on and writes its files
    try:
        return _run_command(prog, body)
    finally:
        sys.stdout = out
        _active.pop()


class _PipeSafe:
    """A text stream that goes quiet, instead of raising, once its reader has gone (BrokenPipeError, e.g.
    `fly.py | head -1`): the command's report is for a reader; its files and its exit code still matter. Any
    other failed write (a full disk) is an OutputError (exit 3), and the stream goes quiet too, so that the
    interpreter's last flush does not fail again."""

    def __init__(self, stream):
        self._stream, self._closed = stream, False

    def write(self, text):
        if not self._closed:
            try:
                return self._stream.write(text)
            except BrokenPipeError:
                self._gone()
            except OSError as exc:      # e.g. a full disk under `> file`: exit 3, one line
                self._failed(exc)
        return len(text)

    def flush(self):
        if not self._closed:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._gone()
            except OSError as exc:
                self._failed(exc)

    def _failed(self, exc: OSError):
        from mjquad.io import OutputError
        self._gone()
        raise OutputError(f"the report could not be written to stdout ({exc.strerror or exc})") from None

    def _gone(self):
        self._closed = True
        with contextlib.suppress(OSError):      # the interpreter's final flush must not fail either
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _run_command(prog: str, body: Callable[[], int]) -> int:
    from mjquad.io import OutputError
    _received.clear()
    _owner[:] = [os.getpid()]
    main_thread = signal.getsignal(signal.SIGINT) is not None and _is_main_thread()
    previous = {}
    hook = sys.unraisablehook
    if main_thread:
        for s in EXIT_SIGNAL:
            previous[s] = signal.signal(s, _on_signal)
        sys.unraisablehook = _unraisable
    try:
        try:
            check_gl_env()
            return body()
        finally:
            if main_thread:
                for s, h in previous.items():
                    signal.signal(s, h)
                sys.unraisablehook = hook
    except KeyboardInterrupt as exc:
        sig = _received[0] if _received else signal.SIGINT
        what = str(exc) if isinstance(exc, Interrupted) else "nothing half-written"
        _fail(f"{prog}: interrupted by {signal.Signals(sig).name}; {what}")
        return EXIT_SIGNAL[sig]
    except BaseException as exc:   # noqa: BLE001 - a signal first, then the kind of failure
        if _received:
            sig = _received[0]
            _fail(f"{prog}: interrupted by {signal.Signals(sig).name}; nothing half-written")
            return EXIT_SIGNAL[sig]
        if isinstance(exc, InputError):
            _fail(f"{prog}: error: {exc}")
            return EXIT_INPUT
        if isinstance(exc, (OutputError, MjquadError)):
            _fail(f"{prog}: error: {exc}")
            return EXIT_OUTPUT
        raise


def _is_main_thread() -> bool:
    import threading
    return threading.current_thread() is threading.main_thread()


def _fail(line: str) -> None:
    sys.stderr.write(" ".join(line.split()) + "\n")   # one line, whatever the message held
    sys.stderr.flush()


class _DefaultsFormatter(argparse.HelpFormatter):
    """Append "(default: X)" to an option's help unless it already says it or there is no default."""

    def _get_help_string(self, action):
        text = action.help or ""
        if ("default" in text or action.default in (None, False, argparse.SUPPRESS)
                or action.option_strings == []):
            return text
        return f"{text} (default: %(default)s)"


def doc_part(doc: str | None, sep: str = "\n", index: int = 0) -> str | None:
    """Part ``index`` of a module's docstring split at ``sep`` (a command's --help description); None when
    there is no such part (``python -OO`` strips the docstrings)."""
    parts = (doc or "").split(sep)
    return parts[index] if index < len(parts) and parts[index] else None


class ArgumentParser(argparse.ArgumentParser):
    """argparse with a one-line error (what was wrong, and where to look) instead of the usage block, and
    the exit codes in the --help epilog."""

    def __init__(self, *args, **kwargs):
        kwargs["formatter_class"] = _DefaultsFormatter
        if _prog:                       # run by launch() under another name: `mjquad fly`
            kwargs["prog"] = _prog[-1]
        kwargs.setdefault("epilog", EXIT_CODES)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        _fail(f"{self.prog}: error: {message} (see {self.prog} --help)")
        sys.exit(EXIT_INPUT)

    def add_seed(self, default: int = 0, help: str = "seed of every random draw"):
        """--seed: an integer in [0, 2^32), the one seed rule of every command."""
        return self.add_argument("--seed", type=seed_arg, default=default,
                                 help=f"{help}, an integer in [0, 2^32) (default {default})")


def seed_arg(text: str) -> int:
    """argparse type of --seed (mjquad.errors.check_seed)."""
    try:
        value = int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer in [0, 2^32), got {text!r}") from None
    try:
        return check_seed(value)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def path_arg(text: str) -> str:
    """argparse type of an output path: not empty (an empty path would mean the current folder)."""
    if text.strip() == "":
        raise argparse.ArgumentTypeError("must not be empty (name a folder or file; '.' for the current folder)")
    return text
