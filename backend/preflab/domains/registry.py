"""The domains a server knows: files from the domains folder plus built-in synthetic ones."""

from __future__ import annotations

import logging
import threading
from pathlib import Path

from preflab.domains.files import read_domain_file
from preflab.domains.model import Domain
from preflab.domains.synthetic import BUILTIN_DIMS, builtin_dim, synthetic_domain
from preflab.errors import DomainError, NotFound

log = logging.getLogger(__name__)


class DomainRegistry:
    """Domains by name.

    Files ``<domains_dir>/*.npz`` are read and checked when the registry is
    built (a bad file stops the server with a message naming it). Built-in
    synthetic domains ``synthetic-d<N>`` are generated the first time they
    are asked for; ``synthetic-d4`` and ``synthetic-d6`` are always listed.
    """

    def __init__(self, domains_dir: Path | None = None) -> None:
        self.domains_dir = domains_dir
        self._domains: dict[str, Domain] = {}
        self._lock = threading.Lock()
        if domains_dir is not None and domains_dir.is_dir():
            for path in sorted(domains_dir.glob("*.npz")):
                if path.name.startswith("."):
                    continue  # a file being written (see write_domain_file)
                self._add_file(path)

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
