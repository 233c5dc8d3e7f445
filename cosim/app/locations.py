"""Where the application finds its files: the shipped scenarios, sweeps and Foxglove layout
(package data of ``cosim.app``), and the folder of built FMUs.

Built FMUs go to ``<checkout>/fmus`` when the package runs from a source checkout (an
editable install, the README's quick start), else to the per-user cache
``<cache>/fmus/<sources hash>`` (``support.toolchain.cache_root``), keyed by the sha256 of every
file the FMUs are built from and of the Python they run in: never into site-packages.
"""

from __future__ import annotations

import sys
from functools import lru_cache
from pathlib import Path

import cosim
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


@lru_cache(maxsize=None)
def fmu_dir() -> Path:
    """The folder ``cosim build`` writes and ``cosim run`` reads (see the module docstring)."""
    root = checkout_root()
    if root is not None:
        return root / "fmus"
    from fmu_sources.build import source_files

    sources = sorted(source_files())
    key = content_key([sys.version, sys.prefix, *map(str, sources)], sources)
    return cache_root() / "fmus" / key[:16]


def fmu_search() -> list[Path]:
    """Folders searched for a scenario's FMUs: ./fmus of the working folder, then fmu_dir()."""
    return list(dict.fromkeys([Path.cwd() / "fmus", fmu_dir()]))


def build_stale_fmus(_scenario=None) -> list[Path]:
    """Build the project's FMUs that are missing or older than their sources into fmu_dir()."""
    from fmu_sources.build import build_all

    out = fmu_dir()
    built = build_all(out, only_stale=True)
    if built:
        print(f"cosim: built {', '.join(p.name for p in built)} in {out}", file=sys.stderr)
    return built


def shipped(folder: Path) -> dict[str, Path]:
    """name -> file of the YAML files shipped in ``folder``."""
    return {p.stem: p for p in sorted(folder.glob("*.yaml"))}


def resolve(argument: str | None, folder: Path = SCENARIO_DIR,
            default: str = DEFAULT_SCENARIO_NAME, what: str = "scenario") -> Path:
    """A command-line scenario (or sweep): an existing file, else a shipped one by name (with
    or without .yaml); NotFoundError listing the shipped ones otherwise."""
    argument = argument or default
    path = Path(argument)
    if path.is_file():
        return path
    names = shipped(folder)
    if path.name == argument and path.stem in names and path.suffix in ("", ".yaml"):
        return names[path.stem]
    raise NotFoundError(f"{argument}: no such {what} file, and no shipped {what} of that name "
                        f"(shipped: {', '.join(names)}; `cosim scenarios` lists them)")
