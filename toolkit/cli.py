"""The ``b2f`` command: one entry point, one subcommand per job.

Each subcommand is a function ``(argv) -> int`` in the ``cli.py`` of the room that owns the job,
named in :data:`COMMANDS` as ``"module"`` (its ``main``) or ``"module:function"``
(:mod:`contracts.commands`). It is imported only when it is run, so ``b2f analyze`` never pays for
torch and ``b2f study serve`` never loads pyrender. A command group (``b2f study ...``) is a module
with a ``SUBCOMMANDS`` table of the same shape as :data:`COMMANDS`; its subcommands are dispatched
here too. Errors a user can fix (a bad
file, a wrong value) are printed as one line and give exit code 2.
"""

from __future__ import annotations

import importlib
import logging
import sys
from collections.abc import Sequence

from b2f import __version__
from contracts.commands import CommandTable, entry_point, split_entry, usage_lines

#: subcommand -> (entry: "module" or "module:function", one-line help)
COMMANDS: CommandTable = {
    "synth": ("b2f.synth.cli", "write a synthetic Motion-X-format dataset"),
    "train": ("b2f.training.cli", "train a B2F model"),
    "generate": ("b2f.inference.cli:generate_main", "generate facial motion for a body clip"),
    "evaluate": ("b2f.evaluation.cli", "evaluate checkpoints (aligned / deranged / static)"),
    "style": ("b2f.inference.cli:style_main", "style embeddings: save, interpolate, perturb"),
    "import-official": ("b2f.official.cli", "convert the authors' B2F weights to a checkpoint"),
    "train-arkit": ("b2f.arkit.cli", "train a FLAME->ARKit converter"),
    "export-faces": ("b2f.export.cli", "export generated faces (ARKit CSV/JSON/NPZ, Motion-X .npy, BVH)"),
    "import-motion": ("b2f.mocap.cli", "import BVH or AMASS motion as a Motion-X clip (SMPL-X, 30 fps)"),
    "beat2": ("b2f.mocap.beat2_cli", "BEAT2 data sets: cut a recording into windows with a train/test split"),
    "render": ("render.cli", "render a side-by-side stimulus video from files"),
    "character": ("render.character.cli", "check a glTF/GLB/VRM character, pose it with a body clip"),
    "study": ("study.cli", "build, check, serve and export perceptual studies"),
    "analyze": ("analysis.cli", "analyze study responses: exclusions, statistics, figures, report"),
    "demo": ("toolkit.demo", "run the whole pipeline on the embedded default"),
}

#: commands the conductor adds to a command group: they join rooms the group itself may not import
#: (``b2f study predict`` joins the study's model observer and the analysis; docs/architecture.md)
GROUP_COMMANDS: dict[str, CommandTable] = {
    "study": {"predict": ("toolkit.predict", "predict the study's result with the model observer, and N for 80 % power")},
}

#: exceptions that mean "bad input" (or a service named on the command line that cannot be
#: reached, such as a Dask scheduler): reported in one line, no traceback
USER_ERRORS = (ValueError, FileNotFoundError, FileExistsError, NotADirectoryError, IsADirectoryError, PermissionError,
               ConnectionError)


def _usage() -> str:
    lines = ["usage: b2f COMMAND [ARGS...]", "", "commands:", *usage_lines(COMMANDS)]
    lines += ["", "Run 'b2f COMMAND --help' for the options of one command."]
    return "\n".join(lines)


def run_subcommand(entry: str, argv: Sequence[str], prog: str) -> int:
    """Import ``entry``'s module and run its command function, turning user errors into one line.

    Parameters
    ----------
    entry : ``"module"`` (its ``main``) or ``"module:function"``; the function takes ``argv``
        and returns the exit code.
    argv : the arguments after the subcommand name.
    prog : the command name used in error messages, e.g. ``"b2f synth"``.
    """
    command = entry_point(entry)
    try:
        code = command(list(argv))
    except USER_ERRORS as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    return int(code or 0)


def main(argv: Sequence[str] | None = None) -> int:
    """Dispatch ``b2f COMMAND ...`` to the subcommand's ``main``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in {"-h", "--help", "help"}:
        print(_usage())
        return 0 if args else 2
    if args[0] == "--version":
        print(f"b2f {__version__}")
        return 0
    name, rest = args[0], args[1:]
    if name not in COMMANDS:
        print(f"b2f: error: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    entry = COMMANDS[name][0]
    group = getattr(importlib.import_module(split_entry(entry)[0]), "SUBCOMMANDS", None)
    if group is not None:
        group = {**group, **GROUP_COMMANDS.get(name, {})}
        if rest and rest[0] in group:
            # b2f study build ...: the group's subcommand, with the same error handling
            return run_subcommand(group[rest[0]][0], rest[1:], f"b2f {name} {rest[0]}")
        if not rest or rest[0] in {"-h", "--help"}:
            print("\n".join([f"usage: b2f {name} SUBCOMMAND [ARGS...]", "", "subcommands:", *usage_lines(group)]))
            return 0 if rest else 2
    return run_subcommand(entry, rest, f"b2f {name}")


if __name__ == "__main__":
    sys.exit(main())
