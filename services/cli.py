"""The `argus` command (DESIGN §8). Each service adds its subcommands through `register`.

Subcommand modules are listed in COMMAND_MODULES; each has `register(subparsers)` which adds
one or more parsers whose `func(args) -> int` runs the command. Imports are lazy where
they are heavy, so `argus --help` stays fast.
"""

from __future__ import annotations

import sys

TYPE_CHECKING = False  # argparse is imported where a command line is parsed (see parser_classes)
if TYPE_CHECKING:
    import argparse

COMMAND_MODULES = [
    "services.common.cli",  # status, watch
    "services.up",  # up
    "services.lola.cli",  # check, replay
    "services.router.cli",  # router
    "services.monitor.cli",  # monitor, spec load/unload/ls
    "services.sim.cli",  # sim
    "services.bridge.cli",  # bridge, cmd
    "services.enactor.cli",  # enact, patrol
    "services.dashboard.cli",  # dashboard
    "services.scenario.cli",  # narrate, scenario
    "services.logger.cli",  # record, report, foxglove
    "services.secure.cli",  # secure init/export/compose/acl/check
    "services.planner.cli",  # plan check/synth/dot, planner
]


# commands whose module is known, so `argus replay ...` imports only that module (not zenoh,
# the planner and every service): start-up is most of a short replay's time
ONLY_MODULE = {"replay": "services.lola.cli", "check": "services.lola.cli"}


def terminal_columns() -> int:
    """The terminal's width as `shutil.get_terminal_size` gives it (COLUMNS, else stdout's
    terminal, else 80), without importing shutil: argparse's formatter imports it for this
    alone, and with it bz2, lzma and zlib, 2-10 ms of a 0.07 s cached `argus replay --native`."""
    import os

    try:
        columns = int(os.environ.get("COLUMNS", ""))
    except ValueError:
        columns = 0
    if columns <= 0:
        try:
            columns = os.get_terminal_size(sys.__stdout__.fileno()).columns
        except (AttributeError, ValueError, OSError):
            columns = 0
    return columns or 80


_CLASSES: list[type] = []


def parser_classes() -> tuple[type[argparse.HelpFormatter], type[argparse.ArgumentParser]]:
    """(HelpFormatter, ArgusParser), defined at their first use, so argparse is imported only
    where a command line is parsed with it: a cached `argus replay --native` never is
    (services/lola/native: cached_command), and argparse's import was ~3 ms of it.

    HelpFormatter: argparse's help formatter given the width it would have measured itself.
    ArgusParser: the parser of `argus` and (as their parser class) of its subcommands:
    HelpFormatter unless a command asks for another formatter."""
    if not _CLASSES:
        import argparse

        class HelpFormatter(argparse.HelpFormatter):
            def __init__(self, prog: str, indent_increment: int = 2, max_help_position: int = 24,
                         width: int | None = None) -> None:
                super().__init__(prog, indent_increment, max_help_position,
                                 terminal_columns() - 2 if width is None else width)

        class ArgusParser(argparse.ArgumentParser):
            def __init__(self, *args, formatter_class=HelpFormatter, **kwargs) -> None:
                super().__init__(*args, formatter_class=formatter_class, **kwargs)

        _CLASSES.extend((HelpFormatter, ArgusParser))
    return _CLASSES[0], _CLASSES[1]


def __getattr__(name: str) -> type:  # services.cli.HelpFormatter and .ArgusParser, as before
    if name in ("HelpFormatter", "ArgusParser"):
        return parser_classes()[name == "ArgusParser"]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    import importlib

    parser = parser_classes()[1](
        prog="argus",
        description="Argus: runtime monitoring of the assumptions a UAV task plan relies on.",
        epilog="Zenoh endpoints come from ARGUS_ZENOH_CONFIG / ARGUS_ZENOH_CONNECT / "
        "ARGUS_ZENOH_LISTEN / ARGUS_ZENOH_MODE (default: a loopback peer mesh, no router).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    only = ONLY_MODULE.get(command or "")
    for name in COMMAND_MODULES if only is None else [only]:
        importlib.import_module(name).register(sub)
    return parser


# options whose value may start with '-' (a negative latitude: ArduPilot's own
# `--home -35.36,149.16,584,353`); argparse would take the value for an option
NEGATIVE_VALUE_OPTIONS = ("--home",)


def join_negative_values(argv: list[str]) -> list[str]:
    """`--home -35.3,149.1,584,353` -> `--home=-35.3,149.1,584,353` (argparse reads a value
    that starts with '-' and is not a plain number as the next option)."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if a in NEGATIVE_VALUE_OPTIONS and nxt is not None and nxt.startswith("-") and nxt[1:2].isdigit():
            out.append(f"{a}={nxt}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def whole_lines() -> None:
    """Under PYTHONUNBUFFERED (how `argus up` and the tests run every child) a `print` is two
    writes, the text and its newline, and the children of `argus up` share one stdout pipe:
    another process's line could land between them (one weather line was glued to the
    narrator's, another came out with no line of its own — a CI run lost it). A line-buffered
    stream hands each line to the pipe in one write, which the pipe keeps whole (< PIPE_BUF)."""
    for stream in (sys.stdout, sys.stderr):
        if getattr(stream, "write_through", False) and hasattr(stream, "reconfigure"):
            stream.reconfigure(write_through=False, line_buffering=True)


def take_back_sigint() -> None:
    """SIGINT is how `argus up`, an operator's Ctrl-C and the tests stop a command gracefully
    (its summary printed, its session closed). A shell starts a background job (`nohup argus up
    &`, a CI runner's script) with SIGINT ignored, and Python then never raises
    KeyboardInterrupt: `argus watch` ran on until killed, its summary lost. So this process's
    own command takes SIGINT back (commands with their own handlers install them later)."""
    import signal

    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def main(argv: list[str] | None = None) -> int:
    whole_lines()
    own_process = argv is None  # this process's own command line, not a caller's list
    if own_process:
        take_back_sigint()
    argv = join_negative_values(sys.argv[1:] if argv is None else list(argv))
    if argv[:1] == ["replay"] and "--native" in argv:
        # a replay compiled before runs before argparse and the command modules are imported
        # (services/lola/native: cached_command; None = anything else, parsed as always)
        try:
            from services.lola.native import cached_command

            rc = cached_command(argv[1:], own_process)
        except KeyboardInterrupt:
            return 130
        except BrokenPipeError:
            return 0
        if rc is not None:
            return rc
    try:
        parser = build_parser(argv[0] if argv else None)
    except KeyboardInterrupt:  # Ctrl-C (or `argus up` stopping) while the modules load
        return 130
    args = parser.parse_args(argv)
    args.own_process = own_process
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0
    except Exception as err:
        # only a command that imported the service layer can raise its duplicate error (so
        # `argus replay` never imports zenoh for this line)
        service = sys.modules.get("services.common.service")
        if service is not None and isinstance(err, service.DuplicateServiceError):
            print(f"argus {args.command}: {err}", file=sys.stderr)
            return 1
        raise


if __name__ == "__main__":
    sys.exit(main())
