"""Domain plug-ins: Python packages that add domains through the ``preflab.domains`` entry points.

A package registers, in its ``pyproject.toml``::

    [project.entry-points."preflab.domains"]
    my-faces = "my_package.preflab_plugin:PLUGIN"

where ``PLUGIN`` is a :class:`DomainPlugin` (or a function of no arguments
returning one). The entry point's name is the plug-in's name. A plug-in does
one or both of:

- ``load``: ships a domain of its own (items, features, stimulus kind, media
  files or live parameters): a function returning a :class:`Domain`, built
  with :func:`media_domain` or :func:`live_domain`. The server registers it
  beside the domain files; it is checked like them.
- ``clip_renderer``: renders the video clips of domain files that name it
  (``metadata["clip_renderer"]``, or the file's own name when that key is
  absent), as ``"module:function"``; the function takes the domain file's
  metadata and folder and returns a clip source (see
  ``preflab_robots.sources``). It is imported only in the clip service's
  worker processes, never in the server.

PrefLab's own domains (JACO, Blossom, imported MuJoCo models, Lunar Lander,
Driving) are plug-ins of the ``preflab`` distribution, found the same way.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.metadata
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from preflab.domains.model import Domain
from preflab.domains.stimuli import mime_type
from preflab.enums import StimulusKind
from preflab.errors import DomainError

log = logging.getLogger(__name__)

ENTRY_POINT_GROUP = "preflab.domains"

#: PrefLab's own plug-ins, as its pyproject.toml declares them (a test keeps the two equal).
#: An install made before the entry points existed lacks them in its metadata; these are
#: then loaded from here, with a warning to reinstall.
BUILTIN_ENTRY_POINTS: dict[str, str] = {
    "jaco-handover": "preflab_robots.plugins:JACO_HANDOVER",
    "blossom-gesture": "preflab_robots.plugins:BLOSSOM_GESTURE",
    "mujoco-model": "preflab_robots.plugins:MUJOCO_MODEL",
    "lunar-lander": "preflab_robots.plugins:LUNAR_LANDER",
    "driving": "preflab_robots.plugins:DRIVING",
}


@dataclass(frozen=True)
class DomainPlugin:
    """What one plug-in contributes (see the module docstring)."""

    name: str
    description: str = ""
    load: Callable[[], Domain] | None = None
    clip_renderer: str | None = None  # "module:function", imported in render workers only
    # The per-item arrays of the domain file a clip is drawn from (its cache key).
    clip_arrays: tuple[str, ...] = ("trajectories",)
    inspector: str | None = None  # "viser": `preflab inspect` shows its MuJoCo scene
    distribution: str = ""  # the package that registered it (filled in on discovery)


def _resolve(value: str) -> Any:
    module, _, attribute = value.partition(":")
    target: Any = importlib.import_module(module)
    for part in attribute.split(".") if attribute else ():
        target = getattr(target, part)
    return target


def _as_plugin(obj: Any, name: str, distribution: str) -> DomainPlugin:
    if callable(obj) and not isinstance(obj, DomainPlugin):
        obj = obj()
    if not isinstance(obj, DomainPlugin):
        raise DomainError(
            f"entry point {name!r} of {distribution or 'an unknown package'} in group "
            f"{ENTRY_POINT_GROUP!r} gives {type(obj).__name__}, not a DomainPlugin"
        )
    if obj.name != name:
        raise DomainError(
            f"entry point {name!r} of {distribution} gives a plug-in named {obj.name!r}; "
            "the entry point's name and the plug-in's must agree"
        )
    return DomainPlugin(**{**obj.__dict__, "distribution": distribution})


def discover() -> dict[str, DomainPlugin]:
    """Every installed plug-in by name; a broken one raises :class:`DomainError` naming it."""
    found: dict[str, DomainPlugin] = {}
    own = False
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        distribution = ep.dist.name if ep.dist is not None else ""
        own = own or distribution == "preflab"
        if ep.name in found:
            raise DomainError(
                f"two installed packages register the domain plug-in {ep.name!r} "
                f"({found[ep.name].distribution} and {distribution}); uninstall one"
            )
        try:
            obj = ep.load()
        except Exception as exc:
            raise DomainError(
                f"the domain plug-in {ep.name!r} of {distribution} ({ep.value}) cannot be "
                f"loaded: {type(exc).__name__}: {exc}"
            ) from exc
        found[ep.name] = _as_plugin(obj, ep.name, distribution)
    if not own:
        log.warning(
            "PrefLab's installed metadata lists none of its own domain plug-ins (an install "
            "older than them); using the built-in list. Reinstall: pip install -e ."
        )
        for name, value in BUILTIN_ENTRY_POINTS.items():
            if name not in found:
                try:
                    obj = _resolve(value)
                except ImportError as exc:  # the robots package is not installed
                    log.info("built-in domain plug-in %s unavailable: %s", name, exc)
                    continue
                found[name] = _as_plugin(obj, name, "preflab")
    return found


def clip_plugin(plugins: dict[str, DomainPlugin], metadata: dict[str, Any]) -> DomainPlugin:
    """The plug-in that renders the clips of a domain file with this metadata; KeyError if none."""
    name = str(metadata.get("clip_renderer") or metadata.get("name"))
    plugin = plugins.get(name)
    if plugin is None or plugin.clip_renderer is None:
        renderers = ", ".join(sorted(n for n, p in plugins.items() if p.clip_renderer)) or "none"
        raise KeyError(
            f"no installed plug-in renders the clips of domain {metadata.get('name')!r} "
            f"(it asks for {name!r}; installed renderers: {renderers})"
        )
    return plugin


def load_clip_renderer(plugin: DomainPlugin) -> Callable[..., Any]:
    """The plug-in's clip-source factory (imports its module)."""
    assert plugin.clip_renderer is not None
    factory = _resolve(plugin.clip_renderer)
    if not callable(factory):
        raise DomainError(f"plug-in {plugin.name!r}: {plugin.clip_renderer} is not callable")
    return factory  # type: ignore[no-any-return]


# ----------------------------------------------------------- domains a plug-in ships


def _base_metadata(
    name: str, features: np.ndarray, *, description: str, variants: Sequence[str]
) -> dict[str, Any]:
    return {
        "name": name,
        "dim": int(features.shape[1]),
        "n_items": int(features.shape[0]),
        "variants": list(variants),
        "synthetic": False,
        "description": description,
        "representation": {"kind": "given by the plug-in", "reconstruction_error": None},
    }


def _checked_features(name: str, features: ArrayLike) -> np.ndarray:
    array = np.asarray(features, dtype=np.float64)
    if array.ndim != 2 or array.shape[0] < 2 or array.shape[1] < 1:
        raise DomainError(f"plug-in domain {name!r}: features must be (n >= 2, d >= 1)")
    if not np.all(np.isfinite(array)):
        raise DomainError(f"plug-in domain {name!r}: features hold NaN or infinite values")
    norms = np.linalg.norm(array, axis=1)
    if norms.max() > 1.0 + 1e-6:
        raise DomainError(
            f"plug-in domain {name!r}: features must lie in the unit ball; row "
            f"{int(norms.argmax())} has norm {norms.max():.6f}"
        )
    return array


def media_domain(
    name: str,
    *,
    features: ArrayLike,
    kind: StimulusKind | str,
    media_dir: Path,
    file_pattern: str,
    description: str = "",
    variants: Sequence[str] = (),
    extra_metadata: dict[str, Any] | None = None,
) -> Domain:
    """A domain whose item ``i`` is the file ``media_dir / file_pattern.format(id=i)``.

    Every file must exist; their digest becomes part of the domain's fingerprint.
    """
    kind = StimulusKind(kind)
    array = _checked_features(name, features)
    extension = file_pattern.rsplit(".", 1)[-1].lower()
    try:
        mime_type(kind, extension)
    except ValueError as exc:
        raise DomainError(f"plug-in domain {name!r}: {exc}") from None
    digest = hashlib.sha256()
    missing = []
    for i in range(len(array)):
        path = Path(media_dir) / file_pattern.format(id=i)
        if not path.is_file():
            missing.append(path.name)
            continue
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    if missing:
        raise DomainError(
            f"plug-in domain {name!r}: {len(missing)} media file(s) missing in {media_dir}: "
            + ", ".join(missing[:5])
        )
    metadata = {
        **_base_metadata(name, array, description=description, variants=variants),
        "has_clips": True,
        "stimulus_kind": kind.value,
        "media": {
            "directory": Path(media_dir).name,
            "file_pattern": file_pattern,
            "extension": extension,
            "count": len(array),
            "sha256": digest.hexdigest(),
        },
        **(extra_metadata or {}),
    }
    return Domain(name=name, features=array, metadata=metadata, source="", media_dir=media_dir)


def live_domain(
    name: str,
    *,
    features: ArrayLike,
    renderer: str,
    parameters: ArrayLike,
    parameter_names: Sequence[str] | None = None,
    options: dict[str, Any] | None = None,
    description: str = "",
    variants: Sequence[str] = (),
    extra_metadata: dict[str, Any] | None = None,
) -> Domain:
    """A domain drawn in the browser by the front-end ``renderer`` from each item's parameters."""
    array = _checked_features(name, features)
    params = np.asarray(parameters, dtype=np.float64)
    if params.ndim != 2 or len(params) != len(array) or not np.all(np.isfinite(params)):
        raise DomainError(
            f"plug-in domain {name!r}: parameters must be finite, one row per item "
            f"({len(array)}), got shape {params.shape}"
        )
    metadata = {
        **_base_metadata(name, array, description=description, variants=variants),
        "has_clips": False,
        "stimulus_kind": StimulusKind.live.value,
        "live_renderer": renderer,
        "live": {
            "parameter_names": list(parameter_names) if parameter_names is not None else None,
            "options": options,
        },
        **(extra_metadata or {}),
    }
    return Domain(name=name, features=array, metadata=metadata, source="", parameters=params)
