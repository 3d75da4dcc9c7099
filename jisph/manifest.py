"""Provenance of committed results: the command, commit, date and machine of a run."""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import subprocess
import sys
from pathlib import Path


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], capture_output=True, text=True, timeout=10,
                             cwd=Path(__file__).resolve().parent)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def machine() -> str:
    """The machine in words: CPU model and count, OS, JAX backend."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        import jax

        backend = f"jax {jax.__version__} on {jax.default_backend()}"
    except Exception:  # noqa: BLE001 - provenance must never break a run
        backend = "jax not loaded"
    return f"{os.cpu_count()} × {cpu}, {platform.system()} {platform.release()}, {backend}"


def write_manifest(out: Path | str, *, command: str | None = None, **extra) -> Path:
    """Write ``out/manifest.json`` (command, commit, date, machine, and ``extra``)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    commit = _git("rev-parse", "HEAD")
    dirty = _git("status", "--porcelain", "--untracked-files=no")
    info = {
        "command": command if command is not None else " ".join([Path(sys.argv[0]).name,
                                                                  *sys.argv[1:]]),
        "commit": (commit or "unknown") + (" (with uncommitted changes)" if dirty else ""),
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "machine": machine(),
        "python": platform.python_version(),
        **extra,
    }
    path = out / "manifest.json"
    path.write_text(json.dumps(info, indent=2, default=str) + "\n")
    return path
