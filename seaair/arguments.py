"""Argument types for the command line: a count, a seed or a time that is out of range is refused by
argparse itself, with the option named (`seaair run: error: argument --episodes: ...`), before any work."""
from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import Any

MAX_SEED = 2**31 - 1  # what every seed parameter of the FMUs and numpy's generators take
# the policy specs agents.policy.load_policy takes, for every command's --policy help
POLICY_HELP = ("contour (mission-1 isoline tracker), planner (mission-2 schedule planner, headings by contour), "
               "planner-offset (the planner plus the constant speed offsets best on training seeds 0-4; "
               "planner-offset:USV,UAV gives them; planner-offset-shielded[:USV,UAV]: the same inside the read "
               "shield), random, or a trained policy folder or name in agents/pretrained/ (NAME+shield: a MADDPG "
               "policy over the planner inside the read shield). A mission-2 built-in takes DDPG headings as "
               "SPEEDS@HEADING, e.g. planner@isotherm-eddy-ddpg")


def count(minimum: int, maximum: int | None = None) -> Callable[[str], int]:
    """An integer in [minimum, maximum]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < minimum or (maximum is not None and value > maximum):
            upper = f" and at most {maximum}" if maximum is not None else ""
            raise argparse.ArgumentTypeError(f"expected at least {minimum}{upper}, got {value}")
        return value

    parse.__name__ = "count"  # argparse names the type in its messages
    return parse


seed = count(0, MAX_SEED)


def seconds(text: str) -> float:
    """A positive, finite number of seconds."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive, finite number of seconds, got {text!r}")
    return value


class Parser(argparse.ArgumentParser):
    """argparse, with a usage error as one line like every other error (`seaair: error: ...`, exit 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"seaair: error: {self.prog}: {message} (see {self.prog} --help)\n")


def swap_options(p: argparse.ArgumentParser) -> None:
    """--swap/--alias/--unit: a one-off partner swap without a scenario file (as its [components.X] table)."""
    p.add_argument("--swap", dest="swaps", action="append", metavar="COMPONENT=FMU", default=[],
                   help="run FMU (a path from here) as COMPONENT, e.g. --swap usv_1=partner.fmu (repeatable; as "
                        "[components.COMPONENT] source)")
    p.add_argument("--alias", dest="aliases", action="append", metavar="COMPONENT.OUR_NAME=FMU_NAME", default=[],
                   help="map one of our names (a role variable or parameter) to the FMU's, e.g. --alias "
                        "usv_1.x=pos_east (repeatable; as [components.COMPONENT] aliases)")
    p.add_argument("--unit", dest="units", action="append", metavar="COMPONENT.FMU_NAME=UNIT", default=[],
                   help="the unit of an FMU variable that declares none, e.g. --unit usv_1.hdg=deg (repeatable; as "
                        "[components.COMPONENT] units)")


def scenario_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """--set values and the --swap/--alias/--unit component overrides, as load_scenario takes them."""
    from .orchestrator.scenario import parse_sets, parse_swaps

    return {**parse_sets(args.sets), **parse_swaps(args.swaps, args.aliases, args.units)}
