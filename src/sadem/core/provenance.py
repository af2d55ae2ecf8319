"""Which versions made a result: recorded in every run's config and checkpoint.

MuJoCo changes contact resolution between releases (the physics check's rates moved
between 4.0.1 and 4.1.0), so a figure is only reproducible with the versions it was
measured with. :data:`MEASURED_WITH` names those of the figures in the documentation.
"""

from __future__ import annotations

import platform
from importlib import metadata

PACKAGES = ("sadem", "mujoco", "torch", "stable-baselines3", "gymnasium", "numpy", "scipy")

MEASURED_WITH = {"mujoco": "4.0.1"}
"""Versions the figures of ``docs/results.md`` and ``docs/benchmarks.md`` were measured with."""


def versions() -> dict[str, str]:
    """``{package: version}`` of Python and the packages that decide a result."""
    found = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = "not installed"
    return found


def version_warnings() -> list[str]:
    """One line per installed package whose version differs from :data:`MEASURED_WITH`."""
    installed = versions()
    return [
        f"{name} {installed.get(name)} is installed; the shipped figures were measured with "
        f"{name} {wanted} (pip install {name}=={wanted} reproduces them)"
        for name, wanted in MEASURED_WITH.items()
        if installed.get(name) != wanted
    ]
