"""Leave in the image's venv only what the service can load (run by docker/Dockerfile's build stage).

    /opt/pimech/bin/python docker/prune.py

Two things installed with the service's requirements are never loaded by it:

* what Open3D requires beyond NumPy (dash, Flask, Werkzeug and theirs: its Plotly drawing and web
  viewer). pimech loads Open3D with that one module stood in (:mod:`pimech._open3d`), so every
  distribution that only Open3D's requirements reach is uninstalled;
* Plotly's Python. pimech serves Plotly's bundle (:func:`pimech.view.plotly_js_path`) and imports
  none of Plotly's modules, so the bundle alone is kept, and nothing only Plotly requires.

What stays is the closure of pimech's own requirements with the extras the image installs, less
those two edges. The Dockerfile's final stage then imports the service, pyarrow's readers and Open3D
(as pimech does) and checks the bundle, so an import that this leaves out fails the build, not a
request.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
from importlib.metadata import Distribution, PackageNotFoundError, distribution, distributions
from pathlib import Path

from pip._vendor.packaging.requirements import Requirement  # pip is here until the Dockerfile removes it

#: Distributions whose requirements the service never loads (see the module's text).
UNFOLLOWED = frozenset({"open3d", "open3d-cpu", "plotly"})
#: Distributions of one module under other names: the one installed stands for the one required
#: (scripts/bootstrap.sh installs open3d-cpu for pimech's ``open3d``).
SAME_MODULE = {"open3d": ("open3d", "open3d-cpu")}
#: Plotly's files that are kept: its bundle, and the package folder that holds it.
PLOTLY_KEPT = "package_data/plotly.min.js"
#: Never uninstalled: the installer, which the Dockerfile removes itself after this script.
INSTALLER = frozenset({"pip", "setuptools", "wheel"})


def canonical(name: str) -> str:
    """A distribution's name as packaging compares names (PEP 503)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def installed(name: str) -> Distribution | None:
    """The installed distribution that provides requirement ``name``, if any."""
    for candidate in SAME_MODULE.get(canonical(name), (name,)):
        try:
            return distribution(candidate)
        except PackageNotFoundError:
            pass
    return None


def needed(root: str, extras: set[str]) -> set[str]:
    """The distributions ``root[extras]`` requires, transitively, less :data:`UNFOLLOWED`'s edges."""
    seen: set[str] = set()
    walked: set[tuple[str, frozenset[str]]] = set()
    stack: list[tuple[str, set[str]]] = [(root, extras)]
    while stack:
        name, wanted = stack.pop()
        dist = installed(name)
        if dist is None:
            continue  # an optional requirement of another platform or Python, or not installed
        key = canonical(dist.metadata["Name"])
        if (key, frozenset(wanted)) in walked:
            continue
        walked.add((key, frozenset(wanted)))
        seen.add(key)
        if key in UNFOLLOWED:
            continue
        for text in dist.requires or []:
            requirement = Requirement(text)
            environments = [{"extra": e} for e in wanted] or [{"extra": ""}]
            if requirement.marker is None or any(requirement.marker.evaluate(env) for env in environments):
                stack.append((requirement.name, set(requirement.extras)))
    return seen


def bundle_only(dist: Distribution) -> None:
    """Remove Plotly's Python, keeping its bundle."""
    package = Path(str(dist.locate_file("plotly")))
    bundle = package / PLOTLY_KEPT
    kept = bundle.read_bytes()
    shutil.rmtree(package)
    bundle.parent.mkdir(parents=True)
    bundle.write_bytes(kept)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--extras", default="service,arrow", help="the extras the image installs")
    args = parser.parse_args()
    keep = needed("pimech", set(args.extras.split(",")))
    present = {canonical(d.metadata["Name"]) for d in distributions()}
    unneeded = sorted(present - keep - INSTALLER)
    if unneeded:
        subprocess.run([sys.executable, "-m", "pip", "uninstall", "-q", "-y", *unneeded], check=True)
    print(f"prune: uninstalled {len(unneeded)} distributions the service never loads: {' '.join(unneeded)}")
    bundle_only(distribution("plotly"))


if __name__ == "__main__":
    main()
