"""Where the project's configuration files are, however it was installed."""
from __future__ import annotations

import math
import os
import re
import sys
from collections.abc import Iterator
from pathlib import Path

import yaml

PACKAGE = "hydraulics_hil"


class ConfigError(Exception):
    """A configuration file is missing or wrong; the message says which and why."""


def config_dir() -> Path:
    """The directory holding the shipped config files.

    Looked up in order: ``$HYDRAULICS_HIL_CONFIG``; the source tree (editable
    install or a checkout); the ament index (``colcon build`` / ROS install);
    ``<prefix>/share/hydraulics_hil/config`` (plain pip install).
    """
    tried: list[Path] = []
    for path in _candidates():
        if (path / "setups.yaml").is_file():
            return path
        tried.append(path)
    raise ConfigError("cannot find the hydraulics_hil config directory (looked in "
                      + ", ".join(str(p) for p in tried)
                      + "); set HYDRAULICS_HIL_CONFIG to the folder holding setups.yaml and the plants' config folders")


def _candidates() -> Iterator[Path]:
    if os.environ.get("HYDRAULICS_HIL_CONFIG"):
        yield Path(os.environ["HYDRAULICS_HIL_CONFIG"])
    yield Path(__file__).resolve().parent.parent / "config"
    try:
        from ament_index_python.packages import get_package_share_directory
        yield Path(get_package_share_directory(PACKAGE)) / "config"
    except (ImportError, LookupError, OSError):  # no ament index, or package not in it
        pass
    yield Path(sys.prefix) / "share" / PACKAGE / "config"


def config_file(name: str | os.PathLike[str]) -> Path:
    """Resolve ``name``: an existing path as given, else a file in :func:`config_dir`."""
    path = Path(name)
    if path.is_file():
        return path
    shipped = config_dir() / path
    if shipped.is_file():
        return shipped
    raise ConfigError(f"config file {str(name)!r} not found (neither as a path nor in {config_dir()})")


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``1.6e9`` as a float (YAML 1.1 wants ``1.6e+9``)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)$
                |^[-+]?(?:[0-9][0-9_]*)\.[0-9_]*$
                |^[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?$
                |^[-+]?\.(?:inf|Inf|INF)$|^\.(?:nan|NaN|NAN)$""", re.X),
    list("-+0123456789."))


def load_yaml(path: str | os.PathLike[str]) -> dict:
    """The YAML mapping in ``path`` (resolved by :func:`config_file`).

    Raises:
        ConfigError: the file is missing, unreadable, not YAML, or not a mapping.
    """
    source = config_file(path)
    try:
        with open(source, encoding="utf-8") as handle:
            data = yaml.load(handle, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"{source}: cannot read: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping of names to values")
    return data


def load_node_parameters(path: str | os.PathLike[str]) -> dict:
    """The ``ros__parameters`` mapping of a ROS params file (``node: {ros__parameters: ...}``,
    the first node's, or ``ros__parameters`` at the top), as a new dict.

    Raises:
        ConfigError: as :func:`load_yaml`, or the file holds no ``ros__parameters``.
    """
    raw = load_yaml(path)
    section = raw if "ros__parameters" in raw else next(iter(raw.values()), None)
    if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
        raise ConfigError(f"{config_file(path)}: expected a ROS params file (node: ros__parameters: ...)")
    return dict(section["ros__parameters"])


POSITIVE_SUFFIXES = ("_hz", "_period_s")           # a rate or a period: > 0
NON_NEGATIVE_SUFFIXES = ("_s", "_mb", "_amplitude_v", "_subscribers")   # a time, a size, an amplitude, a count: >= 0


def check_parameter(name: str, value: object) -> None:
    """A number must be finite (a NaN timeout compares false and would switch the safety
    timeout off silently); rates and periods (``*_hz``, ``*_period_s``, ``rate``) must be
    positive; times, sizes, amplitudes and counts (``*_s``, ``*_mb``, ``*_amplitude_v``,
    ``*_subscribers``) not negative."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return
    if not math.isfinite(value):
        raise ValueError(f"parameter {name} = {value}: must be a finite number")
    if (name == "rate" or name.endswith(POSITIVE_SUFFIXES)) and not value > 0:
        raise ValueError(f"parameter {name} = {value}: must be positive")
    if name.endswith(NON_NEGATIVE_SUFFIXES) and value < 0:
        raise ValueError(f"parameter {name} = {value}: must not be negative")
