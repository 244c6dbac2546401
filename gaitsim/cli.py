"""The gaitsim command line: it only assembles the commands that each capability declares beside its
code (gaitsim/<capability>/cli.py: a TITLE and add_commands(sub)), and turns the errors a user can
cause into one line."""
from __future__ import annotations

import argparse
import importlib
import sys

# In the order `gaitsim --help` lists them: the main job first, the engine last.
CAPABILITIES = ("gaitsim.walking.cli", "gaitsim.search.cli", "gaitsim.foot.cli", "gaitsim.diagnose.cli", "gaitsim.studies.cli",
                "gaitsim.core.cli")


class _Recorder:
    """Passes add_parser through to argparse and remembers each command's one-line help, so that
    --help can list the commands grouped by capability (argparse has no groups of subcommands)."""

    def __init__(self, sub):
        self.sub, self.commands = sub, []

    def add_parser(self, name, **kwargs):
        self.commands.append((name, kwargs.get("help", "")))
        return self.sub.add_parser(name, **kwargs)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="gaitsim", usage="gaitsim [-h] COMMAND ...",
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND", help=argparse.SUPPRESS, prog="gaitsim")
    groups = []
    for name in CAPABILITIES:
        module = importlib.import_module(name)
        recorder = _Recorder(sub)
        module.add_commands(recorder)
        groups.append((module.TITLE, recorder.commands))
    width = max(len(cmd) for _, cmds in groups for cmd, _ in cmds) + 2
    ap.description = ("Predictive forward-dynamic gait simulation. `gaitsim COMMAND --help` describes one command.\n\n"
                      + "\n\n".join(f"{title}:\n" + "\n".join(f"  {cmd:<{width}}{text}" for cmd, text in cmds)
                                    for title, cmds in groups))
    return ap


def main(argv=None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv:  # a bare `gaitsim` gets the grouped list of commands, not one line of error
        parser.print_help(sys.stderr)
        return 2
    args = parser.parse_args(argv)
    from .core.outputs import invocation

    try:
        with invocation(argv, args):
            return args.func(args)
    except KeyboardInterrupt:  # outputs are staged (core/outputs.py): an interrupted run leaves the last one
        print(f"gaitsim {args.command}: interrupted; earlier outputs are as they were", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `gaitsim mjcf | head`: the reader left, which is not an error of ours
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except ValueError as exc:  # every input and output error the package raises is a ValueError
        print(f"gaitsim: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file the command reads is missing or unreadable: its name and why, one line
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"gaitsim: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"gaitsim: out of memory running `gaitsim {' '.join(argv)}`; ask for less (fewer steps, samples "
              "or a coarser output)", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
