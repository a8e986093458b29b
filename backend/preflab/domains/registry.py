"""The domains a server knows: domain files, plug-ins' domains and built-in synthetic ones."""

from __future__ import annotations

import dataclasses
import logging
import threading
from pathlib import Path

from preflab.domains import plugins as domain_plugins
from preflab.domains.files import check_live_parameters, check_media_files, read_domain_file
from preflab.domains.model import Domain
from preflab.domains.stimuli import check_stimulus_metadata
from preflab.domains.synthetic import BUILTIN_DIMS, builtin_dim, synthetic_domain
from preflab.errors import DomainError, NotFound

log = logging.getLogger(__name__)


class DomainRegistry:
    """Domains by name.

    Files ``<domains_dir>/*.npz`` are read and checked when the registry is
    built (a bad file stops the server with a message naming it), then the
    domains that installed plug-ins ship (``preflab.domains`` entry points,
    see :mod:`preflab.domains.plugins`), checked the same way. Built-in
    synthetic domains ``synthetic-d<N>`` are generated the first time they
    are asked for; ``synthetic-d4`` and ``synthetic-d6`` are always listed.
    """

    def __init__(self, domains_dir: Path | None = None, *, plugins: bool = True) -> None:
        self.domains_dir = domains_dir
        self._domains: dict[str, Domain] = {}
        self._lock = threading.Lock()
        self.plugins: dict[str, domain_plugins.DomainPlugin] = {}
        if domains_dir is not None and domains_dir.is_dir():
            for path in sorted(domains_dir.glob("*.npz")):
                if path.name.startswith("."):
                    continue  # a file being written (see write_domain_file)
                self._add_file(path)
        if plugins:
            self.plugins = domain_plugins.discover()
            for plugin in self.plugins.values():
                if plugin.load is not None:
                    self._add_plugin(plugin)

    def _add_plugin(self, plugin: domain_plugins.DomainPlugin) -> None:
        where = f"domain plug-in {plugin.name!r} of {plugin.distribution or 'an unknown package'}"
        assert plugin.load is not None
        try:
            domain = plugin.load()
        except DomainError:
            raise
        except Exception as exc:
            raise DomainError(f"{where} failed to load: {type(exc).__name__}: {exc}") from exc
        if not isinstance(domain, Domain):
            raise DomainError(f"{where}: load() returned {type(domain).__name__}, not a Domain")
        if domain.name in self._domains or builtin_dim(domain.name) is not None:
            other = (
                self._domains[domain.name].source if domain.name in self._domains else "built-in"
            )
            raise DomainError(f"{where}: the domain name {domain.name!r} is taken ({other})")
        check_stimulus_metadata(domain.metadata, where)
        if domain.metadata.get("media") is not None:
            if domain.media_dir is None:
                raise DomainError(f"{where}: a domain with media files must give its media_dir")
            check_media_files(domain.metadata, domain.media_dir, where)
        check_live_parameters(domain.metadata, domain.parameters, where)
        domain = dataclasses.replace(domain, source=f"plugin:{plugin.distribution}")
        self._domains[domain.name] = domain
        log.info(
            "registered domain %s (%d x %d) from %s", domain.name, domain.n_items, domain.dim, where
        )

    def _add_file(self, path: Path) -> None:
        domain = read_domain_file(path)
        dim = builtin_dim(domain.name)
        if dim is not None and domain.fingerprint != synthetic_domain(dim).fingerprint:
            raise DomainError(
                f"{path}: the name {domain.name!r} belongs to a built-in synthetic domain "
                "but the file holds different data; rename the file (and its metadata name)"
            )
        self._domains[domain.name] = domain
        log.info(
            "registered domain %s (%d x %d) from %s", domain.name, domain.n_items, domain.dim, path
        )

    def inspector_of(self, domain: Domain) -> str | None:
        """The 3-D inspector that shows ``domain``: its own metadata's, else its renderer's."""
        if domain.inspector:
            return domain.inspector
        if domain.synthetic or domain.has_media_files:
            return None
        plugin = self.plugins.get(str(domain.metadata.get("clip_renderer") or domain.name))
        return plugin.inspector if plugin is not None else None

    def get(self, name: str) -> Domain:
        with self._lock:
            domain = self._domains.get(name)
            if domain is None:
                dim = builtin_dim(name)
                if dim is None:
                    known = ", ".join(self.names())
                    raise NotFound(f"unknown domain {name!r} (known: {known})")
                domain = synthetic_domain(dim)
                self._domains[name] = domain
            return domain

    def names(self) -> list[str]:
        builtins = [f"synthetic-d{d}" for d in BUILTIN_DIMS]
        return sorted(set(self._domains) | set(builtins))

    def all(self) -> list[Domain]:
        return [self.get(name) for name in self.names()]
