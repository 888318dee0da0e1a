"""The tables a fleet's run report shares between its title page and its fleet pages: the mission's name and
the FMU table with one row per FMU (the components that run it as a span, "usv_0 … usv_23 (24)")."""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from .data import RunData
from .pages import wrap


def _natural(name: str) -> list[Any]:
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", name)]


def _span_text(names: list[str]) -> str:
    """Components for one cell: "usv_0 … usv_23 (24)" for a run of numbered names, else all of them."""
    if len(names) == 1:
        return names[0]
    match = [re.fullmatch(r"(.*?)(\d+)", n) for n in names]
    if all(match) and len({m.group(1) for m in match}) == 1:  # type: ignore[union-attr]
        nums = sorted(int(m.group(2)) for m in match)  # type: ignore[union-attr]
        if nums == list(range(nums[0], nums[0] + len(nums))):
            prefix = match[0].group(1)  # type: ignore[union-attr]
            return f"{prefix}{nums[0]} … {prefix}{nums[-1]} ({len(names)})"
    return ", ".join(names)


def mission_name(run: RunData) -> str:
    return (f"sea–air rendezvous of a fleet (mission 2 for fleets): {len(run.usvs)} USVs, "
            f"{len(run.uavs)} UAVs")


def fleet_fmu_rows(run: RunData) -> list[list[str]]:
    """The FMU table with the components of one FMU (same model, GUID and SHA-256) in one row."""
    roles = {v.name: v.role for v in run.vehicles}
    if run.eddy is not None:
        roles[run.eddy.name] = "eddy"
    groups: dict[tuple[str, ...], list[str]] = {}
    for name, ident in run.fmus.items():
        comp = run.resolved.get("components", {}).get(name, {})
        role = comp.get("role") or roles.get(name, "—")
        key = (str(role), str(ident.get("model", "?")), str(ident.get("fmi_version", "?")), str(ident.get("guid", "?")),
               str(ident.get("sha256", "?")),
               f"{Path(str(ident.get('path', '?'))).name}; {ident.get('generation_tool', '')}")
        groups.setdefault(key, []).append(name)
    return [[wrap(_span_text(sorted(names, key=_natural)), 20), *key[:5], wrap(key[5], 26)]
            for key, names in groups.items()]
