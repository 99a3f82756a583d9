"""`cuecast` — the console command.

Every subcommand is ``main(argv=None)``-style: it gets parsed arguments and
returns an exit status. Errors of the codec's own types become one clear line
on stderr (exit 2); an interrupted run exits 130; anything else is a bug and
is reported as such with a pointer to the log, not a bare traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

from codec.errors import CuecastError

from .cliutil import set_quiet

log = logging.getLogger("cuecast")

#: cuecast's own top-level packages (a missing one of these is a broken install, not a missing extra)
OUR_PACKAGES = ("codec", "encoder", "decoder", "cuecast", "lab", "bench")


@dataclass(frozen=True)
class Command:
    name: str                                   # "cues" or "mark embed"
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    description: str = ""
    side: str = "any"                            # "encoder", "decoder" or "any"
    extra: str = ""                              # the pip extra it needs (default: its side's, "lab" for "any")

    @property
    def install(self) -> str:
        return self.extra or (self.side if self.side in ("encoder", "decoder") else "lab")


def discover() -> list[Command]:
    from . import commands
    out: list[Command] = []
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        mod = importlib.import_module(f"{commands.__name__}.{info.name}")
        out.extend(getattr(mod, "COMMANDS", []))
    return out


def build_parser(cmds: Iterable[Command], prog: str = "cuecast") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=prog, description="French Cued Speech (LPC) for television: encoder, decoder and tools.")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bars, warnings only")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    groups: dict[str, argparse._SubParsersAction] = {}
    for c in sorted(cmds, key=lambda c: c.name):
        words = c.name.split()
        target = sub
        if len(words) == 2:
            if words[0] not in groups:
                gp = sub.add_parser(words[0], help=f"{words[0]} tools (see `{prog} {words[0]} --help`)")
                groups[words[0]] = gp.add_subparsers(dest="subcommand", metavar="SUBCOMMAND")
                groups[words[0]].required = True
            target = groups[words[0]]
        p = target.add_parser(words[-1], help=c.help, description=c.description or c.help,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
        c.add_arguments(p)
        p.set_defaults(_run=c.run, _command=c)
    return parser


def setup_logging(verbose: int, quiet: bool) -> None:
    level = logging.WARNING if quiet else (logging.DEBUG if verbose > 1 else logging.INFO if verbose else logging.WARNING)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)


def main(argv: Sequence[str] | None = None, prog: str = "cuecast", side: str | None = None) -> int:
    cmds = [c for c in discover() if side is None or c.side in (side, "any")]
    parser = build_parser(cmds, prog)
    args = parser.parse_args(argv)
    setup_logging(args.verbose, args.quiet)
    set_quiet(args.quiet)
    try:
        return int(args._run(args) or 0)
    except CuecastError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return e.exit_status
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except ModuleNotFoundError as e:
        if (e.name or "").split(".")[0] in OUR_PACKAGES:
            return _internal_error(prog, e)
        extra = args._command.install
        print(f"{prog}: error: `{prog} {args._command.name}` needs the Python package {e.name!r}, which this "
              f"install does not have: pip install 'cuecast[{extra}]'", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"{prog}: error: out of memory; split the input or give the job more memory", file=sys.stderr)
        return 3
    except Exception as e:
        return _internal_error(prog, e)


def _internal_error(prog: str, e: Exception) -> int:
    """A bug: say so plainly, the full trace only with -vv."""
    log.debug("internal error", exc_info=e)
    print(f"{prog}: internal error: {type(e).__name__}: {e} (run with -vv for the trace, "
          f"and report it with the input that caused it)", file=sys.stderr)
    return 70


if __name__ == "__main__":
    sys.exit(main())
