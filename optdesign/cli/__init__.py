"""The ``optdesign`` command line.

One module per command under :mod:`optdesign.cli`; each defines ``HELP``,
``EXAMPLE``, ``add_arguments(parser)`` and ``run(args) -> int``. Data go to
stdout, messages to stderr; any error a user can cause ends with one line on
stderr and exit code 2; Ctrl-C ends with the one line ``optdesign: interrupted`` and exit
code 130, having written no file.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

__all__ = ["main", "COMMANDS"]

#: Command name -> module under optdesign.cli (in the order ``--help`` lists them).
COMMANDS: dict[str, str] = {
    "solve": "solve",
    "evaluate": "evaluate",
    "pattern": "pattern",
    "examples": "examples",
    "simulate": "simulate",
    "plot": "plot",
    "export": "export",
    "order": "order",
    "identify": "identify",
    "compensate": "compensate",
    "bench": "bench",
}

EXIT_USAGE = 2
#: 128 + SIGINT, as shells report a process ended by Ctrl-C.
EXIT_INTERRUPTED = 130


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see --help)\n")
        raise SystemExit(EXIT_USAGE)


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command (imports each command module, none of the heavy ones)."""
    from .. import __version__

    parser = _Parser(prog="optdesign",
                     description="Optimal measurement poses for the geometric calibration of serial robots.",
                     formatter_class=argparse.RawDescriptionHelpFormatter,
                     epilog="Run 'optdesign COMMAND --help' for an example of each command.")
    parser.add_argument("--version", action="version", version=f"optdesign {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, modname in COMMANDS.items():
        mod = importlib.import_module(f".{modname}", __name__)
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP,
                           epilog="example:\n  " + "\n  ".join(mod.EXAMPLE.strip().splitlines()),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``optdesign`` command; returns the exit code."""
    try:
        return _main(argv)
    except KeyboardInterrupt:
        sys.stderr.write("optdesign: interrupted\n")
        if argv is None:  # run as the program (not called by a host process): it ends now
            _ignore_further_interrupts()
        return EXIT_INTERRUPTED


def _ignore_further_interrupts() -> None:
    """Once interrupted, ignore Ctrl-C: a second SIGINT (Ctrl-C sent to the whole process group,
    or pressed twice) during the interpreter's shutdown printed a traceback from threading's
    atexit handlers instead of the one line already written."""
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _main(argv: Sequence[str] | None) -> int:
    from ..errors import OptdesignError

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        sys.stderr.write(f"optdesign: error: no command given; one of {', '.join(COMMANDS)} "
                         "(see --help)\n")
        return EXIT_USAGE
    import warnings

    from ._common import WARNINGS

    def one_line_warning(message, category, filename, lineno, file=None, line=None):  # noqa: ANN001, ANN202
        # A warning for the user (a lost parameter, ...) is one line like an error, without a source
        # line; --json output lists it too (print_json), for a program that reads stdout only.
        text = " ".join(str(message).split())
        WARNINGS.append(text)
        sys.stderr.write(f"optdesign {args.command}: warning: {text}\n")

    shown, warnings.showwarning = warnings.showwarning, one_line_warning
    WARNINGS.clear()
    try:
        return int(args._run(args) or 0)
    except OptdesignError as e:
        sys.stderr.write(f"optdesign {args.command}: error: {e}\n")
        return EXIT_USAGE
    except BrokenPipeError:
        return 0
    finally:
        warnings.showwarning = shown
