"""One example command line per ``cablecam`` subcommand, shown at the end of its ``--help``.

One table for every command (:data:`EXAMPLES`); :func:`add_examples` puts each into its parser
and refuses a command without one, so a new command cannot ship without its example, and the
tests parse every example against the parser, so none can rot.
"""

from __future__ import annotations

import argparse

__all__ = ["EXAMPLES", "PREFIX", "add_examples"]

PREFIX = "example: "

EXAMPLES: dict[str, str] = {
    "fmu": "cablecam fmu build --fmi-version 3",
    "statics": "cablecam statics --pose 20,20,6 --rho 0.0456 --hover 10",
    "workspace": "cablecam workspace --acceleration 2 --cable-weight --out out/workspace",
    "durations": "cablecam durations --rho 0.0456",
    "run": "cablecam run --cable-density 0.0456 --set platform.m=30 --out out/heavy",
    "reproduce": "cablecam reproduce --densities 0.0456 --planners quintic --out out/repro",
    "dob-design": "cablecam dob-design --cable-density 0.0456 --psi 0.1 0.3 1 --out out/dob",
    "export-ssp": "cablecam export-ssp --out out/ssp",
    "sweep": "cablecam sweep analysis/study/sweeps/example.toml --out out/sweep --workers 2",
    "cosim": "cablecam cosim run ../shared/third_party_fmus/fmi3/BouncingBall.fmu --out out/ball",
    "cosim run": "cablecam cosim run Dahlquist.fmu Feedthrough.fmu --stop 5 --out out/pair",
    "cosim info": "cablecam cosim info system.ssp",
    "cosim check": "cablecam cosim check system.ssp",
    "cosim sweep": "cablecam cosim sweep study.toml --out out/study",
    "robustness": "cablecam robustness --cable-density 0.0456 --paths all --out out/robust",
    "modes": "cablecam modes --pose 20,20,6 --cable-density 0.0456 --out out/modes",
}
"""The example of each command, by its words after ``cablecam``."""


class _KeepsExample(argparse.HelpFormatter):
    """Wraps the help as argparse does, but an example command stays on one line (to copy)."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if text.startswith(PREFIX):
            return indent + text
        return super()._fill_text(text, width, indent)


def _keeping_examples(formatter: type) -> type:
    return (formatter if issubclass(formatter, _KeepsExample)
            else type(f"Example{formatter.__name__}", (_KeepsExample, formatter), {}))


def _commands(parser: argparse.ArgumentParser, prefix: str = ""
              ) -> dict[str, argparse.ArgumentParser]:
    """Every command under ``parser`` by its words (``cosim``, ``cosim run``)."""
    found: dict[str, argparse.ArgumentParser] = {}
    for action in parser._actions:  # argparse keeps subparsers nowhere public
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                words = f"{prefix} {name}".strip()
                found |= {words: sub} | _commands(sub, words)
    return found


def add_examples(parser: argparse.ArgumentParser) -> None:
    """Each command's example as the last line of its ``--help``.

    Raises
    ------
    KeyError
        A command that has no example in :data:`EXAMPLES`.
    """
    commands = _commands(parser)
    missing = sorted(set(commands) - set(EXAMPLES))
    if missing:
        raise KeyError(f"cablecam commands without an example in analysis/cli/examples.py: "
                       f"{', '.join(missing)}")
    for sub in (parser, *commands.values()):
        sub.formatter_class = _keeping_examples(sub.formatter_class)
    for words, sub in commands.items():
        sub.epilog = PREFIX + EXAMPLES[words]
