"""The environment of a batch (recorded in its ``manifest.json`` and ``versions.json``): versions and git state."""

from __future__ import annotations

import contextlib
import importlib.metadata
import platform
import re
import subprocess
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def package_versions() -> dict[str, str | None]:
    """The installed version of every declared dependency (all extras, and extras that are distributions)."""
    specs: list[str] = []
    pyproject = ROOT / "pyproject.toml"
    if pyproject.exists():  # a source checkout: the declaration itself
        project = tomllib.loads(pyproject.read_text()).get("project", {})
        specs = list(project.get("dependencies", []))
        for extra in project.get("optional-dependencies", {}).values():
            specs += extra
    else:  # an installed package
        with contextlib.suppress(importlib.metadata.PackageNotFoundError):
            specs = [s.split(";")[0] for s in importlib.metadata.requires("visrl") or []]
    names: list[str] = []
    for spec in specs:
        if m := re.match(r"\s*([A-Za-z0-9_.\-]+)\s*(?:\[([^\]]*)\])?", spec):
            names += [m.group(1), *(e.strip() for e in (m.group(2) or "").split(",") if e.strip())]
    return installed_versions(dict.fromkeys(names))


def installed_versions(names) -> dict[str, str | None]:
    out = {}
    for name in names:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_state() -> dict:

    def git(*args):
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=30, check=True).stdout

    try:
        commit = git("rev-parse", "HEAD").strip()
        dirty = bool(git("status", "--porcelain").strip())
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit, "dirty": dirty}


def environment_record() -> dict:
    return {
        "python": platform.python_version(),
        "platform": platform.platform(terse=True),
        "packages": package_versions(),
    }
