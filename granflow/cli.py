"""Command-line entry point: ``granflow simulate | average | layering | import | export``.

Each subcommand's parser and implementation live with its package (:mod:`granflow.dem.cli`,
:mod:`granflow.cg.cli`, :mod:`granflow.io.cli`); this module only dispatches, so
``granflow --help`` stays cheap. The subcommands report bad input themselves (one line, exit
code 2, docs/errors.md); what reaches this level is reported in one line too: Ctrl-C (exit
code 130), an out-of-memory or an operating-system error such as a full disk (exit code 1).
"""

import sys

COMMANDS = {
    "simulate": ("granflow.dem.cli", "main", "run a plane-shear DEM simulation"),
    "average": ("granflow.cg.cli", "average_main", "coarse-grain a run directory into profiles"),
    "layering": ("granflow.cg.cli", "layering_main", "solid fraction on lines, slices and windows"),
    "import": ("granflow.io.cli", "import_main", "a LAMMPS/LIGGGHTS run as a run directory"),
    "export": ("granflow.io.cli", "export_main", "snapshots for OVITO and ParaView"),
}


def _usage() -> str:
    lines = ["usage: granflow COMMAND [ARGS...]", "", "commands:"]
    lines += [f"  {name:<10} {help_}" for name, (_, _, help_) in COMMANDS.items()]
    lines.append("\n'granflow COMMAND --help' lists the options of a command.")
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    if argv[0] == "--version":
        from granflow import __version__

        print(__version__)
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"granflow: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    module_name, func_name, _ = COMMANDS[name]
    import importlib

    try:
        func = getattr(importlib.import_module(module_name), func_name)
        return int(func(rest) or 0)
    except KeyboardInterrupt:
        print(f"granflow {name}: interrupted (SIGINT)", file=sys.stderr)
        return 130
    except MemoryError:
        print(f"granflow {name}: error: out of memory (set GRANFLOW_MAX_MEMORY_MB to what this "
              "machine can give, so that the estimate refuses such a job before it starts)",
              file=sys.stderr)  # fmt: skip
        return 1
    except OSError as exc:
        print(f"granflow {name}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
