"""What a master step can end with besides success: an error, or an FMU's request to end the simulation, and
how an element of a port is named in messages. Apart from master.py so that the compiled loop
(native_loop.py), which the master uses, can raise the same errors without importing the master."""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    from .fmu import Port


class MasterError(RuntimeError):
    pass


@dataclass(frozen=True)
class Termination:
    """An FMU asked to end the simulation, and the master stopped at the communication point `time`."""

    component: str  # the (first) component that asked
    time: float  # the communication point the master stopped at [s]
    reason: str  # what the FMU did, e.g. "fmi3DoStep set terminateSimulation in the step from t = 8.5"
    others: tuple[str, ...] = ()  # components that asked in the same step too

    def message(self) -> str:
        also = f" (and {', '.join(self.others)})" if self.others else ""
        return f"{self.component}{also} asked to terminate the simulation at t = {self.time:g} s: {self.reason}"


def element_name(port: Port, element: int) -> str:
    """The variable (and for an array the element, row-major) holding a port's buffer element."""
    for v, start in zip(port.variables, port.offsets):
        if element < start + v.size:
            return v.name if not v.shape else f"{v.name}[{element - start}]"
    return f"#{element}"
