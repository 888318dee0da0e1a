"""What every benchmark prints and keeps: one JSON object on stdout and under bench/results/, with the
machine it ran on."""
from __future__ import annotations

import json
import os
import platform
import shlex
import sys
from pathlib import Path
from typing import Any


def machine() -> dict[str, Any]:
    """Python, CPUs and the 1-minute load average at the end of the run (the machine is shared)."""
    return {"python": platform.python_version(), "platform": platform.platform(), "cpu_count": os.cpu_count(),
            "load_1min": round(os.getloadavg()[0], 2)}


def invocation() -> str:
    """The benchmark's command line as it was run (every option, --out included), to rerun it as it was."""
    return shlex.join(["python", f"bench/{Path(sys.argv[0]).name}", *sys.argv[1:]])


def publish(result: dict[str, Any], path: Path | None) -> None:
    """Print `result` as JSON and write it to `path` (None: print only)."""
    text = json.dumps(result, indent=2)
    print(text)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text + "\n", encoding="utf-8")
