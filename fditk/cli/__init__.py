"""The ``fditk`` command line: parses, calls the library, prints and writes the result."""
from __future__ import annotations

import argparse
import os
import sys

from fditk.cli import (bank, codegen, convert, detect, diagnose, excite, fleet, fmu,
                       residual)
from fditk.cli.common import UserError, plan_command_outputs, positive_float
from fditk.errors import FditkError
from fditk.model.plugins import load_effect_plugins

__all__ = ["build_parser", "main", "UserError"]

EPILOG = """outputs: --json and --out take - (or /dev/stdout) for standard output; the
command's text then goes to standard error.  Nothing is replaced without --force.

examples:
  fditk robots
  fditk residual log.csv --robot panda --gain 50 --out r.csv --json summary.json
  fditk residual log.csv --robot my_arm.urdf --out r.csv --report report/
  fditk diagnose log.csv --robot panda --report report/ --json diagnosis.json
  fditk diagnose log.csv --model report/model.toml
  fditk diagnose my.csv --robot ur5 --columns time=t,position_*=q_*,velocity_*=dq_*,effort_*=tau_*
  fditk detect log.csv --robot panda --nominal-until 5 --json - | jq .events
  fditk excite --robot ur5 --from diagnosis.json --duration 20 --out traj.csv --report ex/
  fditk codegen --robot ur5 --out ur5_residual/
"""

COLUMNS_HELP = ("rename the log's columns right after reading: SOURCE=TARGET pairs, '*' "
                "standing for the same text on both sides, e.g. time=t,position_*=q_*,"
                "velocity_*=dq_*,effort_*=tau_* or q*=q_*,qd*=dq_*; or a .toml / .json file "
                "of such pairs (columns no pair names keep their names)")
VELOCITY_HELP = ("for logs without dq_<joint> columns: derive the velocities from the "
                 "positions with a Savitzky-Golay differentiator (local quadratic fit on the "
                 "log's own time stamps, zero phase, -3 dB at --velocity-cutoff); a log's own "
                 "dq columns are kept")


def build_parser():
    from fditk import __version__
    from fditk.cli.common import LOG_FORMATS, force_help

    p = argparse.ArgumentParser(
        prog="fditk",
        description="Model-based fault detection, isolation and model-discrepancy diagnosis "
                    "of robots.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"fditk {__version__}",
                   help="print fditk's version and exit")
    p.add_argument("--plugin", action="append", default=[], metavar="MODULE|FILE.py",
                   help="import a module (or .py file) that registers your own effects "
                        "before the command runs, so model files naming them load; "
                        "repeatable (packages can use the 'fditk.effects' entry point)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    def common(sp, command=None):
        sp.add_argument("--json", metavar="PATH", help="write the machine-readable result "
                        "here (- : standard output, the text then goes to standard error)")
        if "--force" not in sp._option_string_actions:
            sp.add_argument("--force", action="store_true", help="replace existing outputs")
        name = command or (sp.prog.split() + [""])[1]
        sp._option_string_actions["--force"].help = force_help(sp, name)

    def log_args(sp):
        """--columns and --velocity-from-position: every command that reads robot logs."""
        from fditk.io.columns import DEFAULT_VELOCITY_CUTOFF, SG_HALF_POWER

        sp.add_argument("--columns", metavar="MAP|FILE", help=COLUMNS_HELP)
        sp.add_argument("--velocity-from-position", action="store_true", help=VELOCITY_HELP)
        sp.add_argument("--velocity-cutoff", type=positive_float,
                        default=DEFAULT_VELOCITY_CUTOFF, metavar="HZ",
                        help="-3 dB frequency of --velocity-from-position [Hz] (default "
                        f"{DEFAULT_VELOCITY_CUTOFF:g}: a window of "
                        f"+-{SG_HALF_POWER / (2 * 3.141592653589793):.4f}/HZ s; choose it "
                        "above the motion's bandwidth, below the position noise's)")

    def model_args(sp, many=False):
        if many:
            sp.add_argument("logs", nargs="+", metavar="LOG", help=f"{LOG_FORMATS}; several "
                            "logs of the same robot are fitted together")
        else:
            sp.add_argument("log", metavar="LOG", help=LOG_FORMATS)
        sp.add_argument("--robot", metavar="NAME|URDF", help="robot short name (fditk robots) "
                        "or URDF path")
        sp.add_argument("--model", metavar="TOML", help="model file (robot + effects), e.g. "
                        "the one a diagnosis wrote")
        sp.add_argument("--gain", type=positive_float, default=50.0, metavar="K",
                        help="residual gain K in 1/s (default 50)")
        log_args(sp)

    common.log_args = log_args          # for commands that read logs without model_args
    for module in (residual, diagnose, detect, excite, fmu, bank, codegen, convert, fleet):
        module.register(sub, common, model_args)
    return p


def _flags_of(parser, command) -> dict:
    """``{parameter name: flag}`` of a command's options (``nominal_until: --nominal-until``),
    its sub-commands' included."""
    def collect(p):
        out = {}
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                for child in a.choices.values():
                    out.update(collect(child))
            elif a.option_strings and a.option_strings[-1].startswith("--") \
                    and a.help != argparse.SUPPRESS:
                out[a.dest] = a.option_strings[-1]
        return out

    for action in parser._subparsers._group_actions:          # the COMMAND sub-parsers
        if command in action.choices:
            return collect(action.choices[command])
    return {}


def _flag_words(exc: FditkError, flags: dict) -> str:
    """The library's message with the parameters it is about spelled as flags.

    The error names them (:attr:`fditk.errors.FditkError.parameters`): of those the command
    has an option for, ``nominal_until=-1.0`` becomes ``--nominal-until -1.0`` and
    ``force=True`` ``--force``; the rest of the message is kept.
    """
    return exc.spelled(flags)


def main(argv=None) -> int:
    """Run ``fditk``; returns the exit code.

    An error fditk raises on purpose (:class:`fditk.errors.FditkError`: bad input, a file
    that may not be overwritten, a machine that cannot build or run something) prints
    ``fditk <command>: error: <message>`` and returns 2; anything else is a bug and
    surfaces with its traceback.  Output piped into a program that stops reading
    (``| head``) is cut quietly: the command goes on and writes its files (``--json``,
    ``--out``, reports) and its exit code is as if it had printed everything.

    An output named ``-`` (or ``/dev/stdout``) is written to standard output when the
    command ends well, and the command's text then goes to standard error, so
    ``fditk detect ... --json - | jq`` reads JSON only; no file named ``-`` is made.
    ``--columns`` is parsed (:func:`fditk.io.columns.parse_columns`) before any log is read.

    A command's outputs are all or nothing (:class:`fditk.io.files.OutputTransaction`):
    a report folder appears whole at the end, and a run that fails or is interrupted
    leaves none of its files.  Ctrl-C returns 130 and SIGTERM 143, each with one line.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.parse_args([args.command, "--help"] if args.command else ["--help"])
        return 0
    from fditk.io.files import OutputTransaction, is_stdout, stdout_to

    stdout = sys.stdout
    # an output on standard output (--json -, --out -): the text goes to standard error
    piped = any(is_stdout(getattr(args, d, None)) for d in ("json", "out", "save_model"))
    sys.stdout = _ReaderGone(sys.stderr if piped else stdout)
    previous = _on_signals()
    try:
        load_effect_plugins(args.plugin)
        plan = plan_command_outputs(args)
        if getattr(args, "columns", None):
            from fditk.io.columns import parse_columns

            args.columns = parse_columns(args.columns)
        with stdout_to(stdout), \
                OutputTransaction([plan["--report"]] if "--report" in plan else []):
            args.func(args)
        sys.stdout.flush()
    except FditkError as exc:
        msg = _flag_words(exc, _flags_of(parser, args.command))
        print(f"fditk {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader went away where the text is not ours to guard (Python's recipe): what
        # is still buffered goes nowhere, so the flush at exit cannot fail again
        _stdout_to_devnull()
        return 1
    except (KeyboardInterrupt, Terminated) as exc:
        code, name = (143, "SIGTERM") if isinstance(exc, Terminated) else (130, "SIGINT")
        print(f"fditk {args.command}: interrupted ({name}); no output was left "
              "half-written", file=sys.stderr)
        return code
    finally:
        sys.stdout = stdout
        _restore_signals(previous)
    return 0


class Terminated(BaseException):
    """SIGTERM while a command runs: unwinds like Ctrl-C, so every temporary file and
    unfinished output is removed on the way out (exit code 143)."""


def _on_signals():
    """SIGTERM raises :class:`Terminated` and SIGINT ``KeyboardInterrupt`` while a command
    runs (in the main thread only; elsewhere signals are not ours to take)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def terminated(signum, frame):
        raise Terminated()
    return {signal.SIGTERM: signal.signal(signal.SIGTERM, terminated),
            signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler)}


def _restore_signals(previous):
    import signal

    for sig, handler in (previous or {}).items():
        signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


class _ReaderGone:
    """``sys.stdout`` while a command runs: when the reader goes away (``| head``) the
    rest of the text goes to ``os.devnull`` and the command goes on, so the files it
    writes after printing (``--json``, ``--out``, reports) are still written."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text):
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            _stdout_to_devnull()
            return len(text)

    def flush(self):
        try:
            self._stream.flush()
        except BrokenPipeError:
            _stdout_to_devnull()

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _stdout_to_devnull():
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.__stdout__.fileno())
    os.close(devnull)
