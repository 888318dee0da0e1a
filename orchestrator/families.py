"""Scenario families: parameters and mission settings drawn anew for every episode.

Where a scenario gives a value, it may give a distribution instead, as a TOML table:

    [parameters]
    "eddy.noise_std" = { uniform = [0.0, 2.1] }                    # lo <= hi
    "usv_0.psi0" = { normal = [1.15, 0.3], clip = [0.0, 2.3] }     # mean, std >= 0; clip optional
    "eddy.wiggle_mode" = { choice = [2, 3, 4], weights = [1, 2, 1] }  # any values; weights optional

    [mission]
    launch_time = { uniform = [3600, 14400] }
    polarity = { choice = ["warm", "cold"], draw = "core" }
    # and a coupled key in [parameters]: "eddy.dT" = { choice = [2.0, -2.0], draw = "core" }

Each distribution turns one number u in [0, 1) into its value: a uniform's quantile lo + u (hi - lo), a
normal's mean + std * z(u) (then clipped to `clip`; without it a draw stays within mean -/+ 8.3 std, the
farthest 53 bits of u reach), a choice's option at u along the cumulative weights. An option of a choice
may itself be a distribution table (a mixture: the choice picks it, then it draws from its own stream).

u comes from a hash of (episode seed, stream): the stream is the key (`eddy.noise_std`,
`mission.launch_time`), so the same seed gives the same value, every key draws independently of the
others, and adding a distribution to one key shifts no other key's draw. `draw = "NAME"` puts keys on a
shared stream: they get the same u, which couples them (choices of equal length pick the same position,
uniforms the same quantile): a warm core's anomaly, swirl and the mission's polarity together.

Seeds from HELDOUT_SEED_MIN up are held out for evaluation suites: training never draws them.
"""
from __future__ import annotations

import difflib
import hashlib
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from statistics import NormalDist
from typing import Any

from .scenario_schema import ScenarioError

HELDOUT_SEED_MIN = 1_000_000  # evaluation suites' seeds are >= this; training's episodes stay below it
KINDS = ("uniform", "normal", "choice")
OPTIONS = {"uniform": (), "normal": ("clip",), "choice": ("weights",)}
NORMAL_REACH = 8.3  # |z| of the farthest normal draw: u is at least 2**-54 from 0 and 1
SYNTAX = ('a distribution: { uniform = [lo, hi] }, { normal = [mean, std] } (optionally clip = [lo, hi]) or '
          '{ choice = [a, b, ...] } (optionally weights = [...]), each optionally with draw = "NAME"')
_NORMAL = NormalDist()

__all__ = ["HELDOUT_SEED_MIN", "KINDS", "Distribution", "draw_all", "is_distribution", "parse_distribution",
           "unit_draw"]


def unit_draw(seed: int, stream: str) -> float:
    """The number in (0, 1) that `stream` draws for episode `seed`: a hash of both, the same on every machine."""
    digest = hashlib.blake2b(f"{int(seed)}/{stream}".encode(), digest_size=8).digest()
    return ((int.from_bytes(digest, "big") >> 11) + 0.5) / 2.0**53


def is_distribution(value: Any) -> bool:
    """Whether a scenario value is a distribution table (every other value is a number, string, bool or list)."""
    return isinstance(value, dict)


@dataclass(frozen=True)
class Distribution:
    """One key's distribution: `key` is its --set name (`eddy.noise_std`, `mission.launch_time`)."""

    key: str
    kind: str
    args: tuple[Any, ...]           # (lo, hi), (mean, std) or the options
    clip: tuple[float, float] | None = None
    weights: tuple[float, ...] | None = None
    draw: str | None = None          # a shared stream's name
    stream_name: str = ""            # the stream without `draw` (the key; an option's: key/choice/i)

    @property
    def stream(self) -> str:
        return f"draw:{self.draw}" if self.draw else (self.stream_name or self.key)

    def sample(self, seed: int) -> Any:
        """This distribution's value for episode `seed`."""
        u = unit_draw(seed, self.stream)
        if self.kind == "uniform":
            lo, hi = self.args
            return float(lo + u * (hi - lo)) if hi > lo else float(lo)
        if self.kind == "normal":
            mean, std = self.args
            value = float(mean + std * _NORMAL.inv_cdf(u))
            return min(max(value, self.clip[0]), self.clip[1]) if self.clip else value
        option = self.args[self._index(u)]
        return option.sample(seed) if isinstance(option, Distribution) else option

    def _index(self, u: float) -> int:
        weights = self.weights or (1.0,) * len(self.args)
        target, total = u * sum(weights), 0.0
        for i, w in enumerate(weights):
            total += w
            if target < total:
                return i
        return max(i for i, w in enumerate(weights) if w > 0)  # rounding at the top end

    def support(self) -> list[Any]:
        """Values that bound what it draws: a uniform's ends, a clipped normal's clip (else mean -/+ 8.3 std),
        every option of a choice (an option that is a distribution: its own support). A check that holds for
        these (and is an interval for numbers) holds for every draw."""
        if self.kind == "uniform":
            return [float(a) for a in self.args]
        if self.kind == "normal":
            mean, std = self.args
            return list(self.clip) if self.clip else [mean - NORMAL_REACH * std, mean + NORMAL_REACH * std]
        out: list[Any] = []
        for option in self.args:
            out += option.support() if isinstance(option, Distribution) else [option]
        return out

    @property
    def real(self) -> bool:
        """Whether it draws real numbers (a uniform, a normal, or a choice with one among its options)."""
        return self.kind != "choice" or any(isinstance(o, Distribution) and o.real for o in self.args)

    def table(self) -> dict[str, Any]:
        """The distribution as the scenario file writes it."""
        args = [o.table() if isinstance(o, Distribution) else o for o in self.args]
        out: dict[str, Any] = {self.kind: args}
        if self.clip is not None:
            out["clip"] = list(self.clip)
        if self.weights is not None:
            out["weights"] = list(self.weights)
        if self.draw is not None:
            out["draw"] = self.draw
        return out


def draw_all(family: Mapping[str, Distribution], seed: int) -> dict[str, Any]:
    """Every key's value for episode `seed`, by key."""
    return {key: dist.sample(seed) for key, dist in family.items()}


# ---- parsing, with errors that name the file, the key and what was expected ----------------------------


def _number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _error(where: str, file_key: str, expected: str, got: Any) -> ScenarioError:
    return ScenarioError(f"{where}: key '{file_key}': expected {expected}, got {got!r}")


def _pair(where: str, file_key: str, name: str, value: Any, what: str) -> tuple[float, float]:
    """Two finite numbers [a, b]."""
    if not isinstance(value, list) or len(value) != 2:
        n = (f"{len(value)} value{'' if len(value) == 1 else 's'}" if isinstance(value, list) else "not a list")
        raise _error(where, f"{file_key}.{name}", f"{name} = [{what}], two numbers ({n})", value)
    if not all(_number(x) for x in value):
        raise _error(where, f"{file_key}.{name}", f"{name} = [{what}] of finite numbers", value)
    return value[0], value[1]


def parse_distribution(value: Any, key: str, where: str, file_key: str | None = None,
                       stream_name: str | None = None) -> Distribution:
    """A distribution table checked and parsed. `key` is the --set name it is drawn for, `file_key` the dotted
    key of the file (`parameters.eddy.a`) that messages name; a mistake raises ScenarioError naming `where`
    (the file), that key and what was expected."""
    file_key = file_key or key
    if not isinstance(value, dict):
        raise _error(where, file_key, SYNTAX, value)
    kinds = [k for k in value if k in KINDS]
    if len(kinds) != 1:
        unknown = [k for k in value if k not in (*KINDS, "draw", *(o for opts in OPTIONS.values() for o in opts))]
        close = difflib.get_close_matches(unknown[0], KINDS, n=1) if unknown else []
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        what = "one kind of distribution, not " + " and ".join(kinds) if kinds else SYNTAX
        raise ScenarioError(f"{_error(where, file_key, what, value)}{hint}")
    kind = kinds[0]
    allowed = (kind, *OPTIONS[kind], "draw")
    for k in value:
        if k not in allowed:
            close = difflib.get_close_matches(k, allowed, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else f"; allowed keys: {', '.join(allowed)}"
            raise ScenarioError(f"{where}: unknown key '{file_key}.{k}' of a {kind} distribution{hint}")
    draw = value.get("draw")
    if draw is not None and not (isinstance(draw, str) and draw):
        raise _error(where, f"{file_key}.draw", "a non-empty name of a shared draw", draw)
    stream_name = stream_name or key
    args = value[kind]
    if kind == "uniform":
        lo, hi = _pair(where, file_key, "uniform", args, "lo, hi")
        if lo > hi:
            raise _error(where, f"{file_key}.uniform", "uniform = [lo, hi] with lo <= hi", args)
        return Distribution(key, kind, (lo, hi), draw=draw, stream_name=stream_name)
    if kind == "normal":
        mean, std = _pair(where, file_key, "normal", args, "mean, std")
        if std < 0:
            raise _error(where, f"{file_key}.normal", "normal = [mean, std] with std >= 0", args)
        clip = None
        if "clip" in value:
            clip = _pair(where, file_key, "clip", value["clip"], "lo, hi")
            if clip[0] > clip[1]:
                raise _error(where, f"{file_key}.clip", "clip = [lo, hi] with lo <= hi", value["clip"])
        return Distribution(key, kind, (mean, std), clip=clip, draw=draw, stream_name=stream_name)
    if not isinstance(args, list) or not args:
        raise _error(where, f"{file_key}.choice", "choice = [a, b, ...], a non-empty list of options", args)
    options = tuple(parse_distribution(o, key, where, f"{file_key}.choice[{i}]", f"{stream_name}/choice/{i}")
                    if is_distribution(o) else o for i, o in enumerate(args))
    weights = None
    if "weights" in value:
        w = value["weights"]
        if (not isinstance(w, list) or len(w) != len(args) or not all(_number(x) and x >= 0 for x in w)
                or sum(w) <= 0):
            raise _error(where, f"{file_key}.weights", f"weights = [...], {len(args)} numbers >= 0 (one per option) "
                         "with a positive sum", w)
        weights = tuple(float(x) for x in w)
    return Distribution(key, kind, options, weights=weights, draw=draw, stream_name=stream_name)


def shared_draws(family: Iterable[Distribution]) -> dict[str, list[str]]:
    """The keys on each shared stream (`draw = "NAME"`), for documentation and checks."""
    out: dict[str, list[str]] = {}
    for d in family:
        if d.draw:
            out.setdefault(d.draw, []).append(d.key)
    return out
