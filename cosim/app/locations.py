"""Where the application finds its files: the shipped scenarios, sweeps and Foxglove layout
(package data of ``cosim.app``), and the folder of built FMUs.

Built FMUs go to ``<checkout>/fmus`` when the package runs from a source checkout (an
editable install, the README's quick start). An installed binary wheel carries them, built
from its sources (``fmu_sources/prebuilt/``, with the key of those sources in its
``manifest.json``): they are used as they are, never rebuilt, never written. Otherwise (an
install from the sdist, or sources edited after the install) they go to the per-user cache
``<cache>/fmus/<sources hash>`` (``support.toolchain.cache_root``), keyed by the sha256 of every
file the FMUs are built from and of the Python they run in: never into site-packages.
"""

from __future__ import annotations

import json
import sys
from functools import lru_cache
from pathlib import Path

import cosim
import fmu_sources
from support.toolchain import cache_root, content_key

APP_DIR = Path(__file__).resolve().parent
SCENARIO_DIR = APP_DIR / "scenarios"
SWEEP_DIR = APP_DIR / "sweeps"
FOXGLOVE_LAYOUT = APP_DIR / "foxglove" / "twin_layout.json"
FOXGLOVE_LIVE_LAYOUT = APP_DIR / "foxglove" / "twin_live_layout.json"  # cosim run --live
DEFAULT_SCENARIO_NAME = "paper_ctc_twin"


class NotFoundError(ValueError):
    """A scenario or sweep named on the command line is neither a file nor a shipped one."""


def checkout_root() -> Path | None:
    """The source checkout the package runs from, or None for an installed package."""
    root = Path(cosim.__file__).resolve().parents[1]
    if (root / "pyproject.toml").is_file() and (root / "fmu_sources").is_dir():
        return root
    return None


PREBUILT_FMUS = Path(fmu_sources.__file__).resolve().parent / "prebuilt"  # in a binary wheel
PREBUILT_MANIFEST = "manifest.json"


@lru_cache(maxsize=None)
def prebuilt_fmus() -> Path | None:
    """The FMUs an installed wheel carries, when they were built from the sources installed
    (else None: an install from the sdist, or sources edited since)."""
    try:
        manifest = json.loads((PREBUILT_FMUS / PREBUILT_MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    from fmu_sources.build import sources_key

    return PREBUILT_FMUS if manifest.get("sources") == sources_key() else None


@lru_cache(maxsize=None)
def built_fmu_dir() -> Path:
    """The folder ``cosim build`` writes by default: the checkout's fmus/ or the per-user cache
    (see the module docstring), never the wheel's prebuilt FMUs."""
    root = checkout_root()
    if root is not None:
        return root / "fmus"
    from fmu_sources.build import source_files

    sources = sorted(source_files())
    key = content_key([sys.version, sys.prefix, *map(str, sources)], sources)
    return cache_root() / "fmus" / key[:16]


def fmu_dir() -> Path:
    """The folder ``cosim run`` reads the project's FMUs from (see the module docstring)."""
    if checkout_root() is None and prebuilt_fmus() is not None:
        return prebuilt_fmus()
    return built_fmu_dir()


def fmu_search() -> list[Path]:
    """Folders searched for a scenario's FMUs: ./fmus of the working folder, then fmu_dir()."""
    return list(dict.fromkeys([Path.cwd() / "fmus", fmu_dir()]))


def build_stale_fmus(_scenario=None) -> list[Path]:
    """Build the project's FMUs that are missing or older than their sources into fmu_dir()
    (nothing for a wheel's prebuilt FMUs: built from these very sources)."""
    from fmu_sources.build import FMI_VERSIONS, build_all

    out = fmu_dir()
    if out == prebuilt_fmus():
        return []
    built = build_all(out, only_stale=True, fmi=FMI_VERSIONS)
    if built:
        print(f"cosim: built {', '.join(p.name for p in built)} in {out}", file=sys.stderr)
    return built


def shipped(folder: Path) -> dict[str, Path]:
    """name -> file of the YAML files shipped in ``folder``."""
    return {p.stem: p for p in sorted(folder.glob("*.yaml"))}


def resolve(
    argument: str | None,
    folder: Path = SCENARIO_DIR,
    default: str = DEFAULT_SCENARIO_NAME,
    what: str = "scenario",
) -> Path:
    """A command-line scenario (or sweep): an existing file, else a shipped one by name (with
    or without .yaml); NotFoundError listing the shipped ones otherwise."""
    argument = argument or default
    path = Path(argument)
    if path.is_file():
        return path
    names = shipped(folder)
    if path.name == argument and path.stem in names and path.suffix in ("", ".yaml"):
        return names[path.stem]
    raise NotFoundError(
        f"{argument}: no such {what} file, and no shipped {what} of that name "
        f"(shipped: {', '.join(names)}; `cosim scenarios` lists them)"
    )
