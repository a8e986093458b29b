"""Domains: named datasets of items with feature vectors (robot trajectories or synthetic)."""

from preflab.domains.files import read_domain_file, write_domain_file
from preflab.domains.model import Domain
from preflab.domains.registry import DomainRegistry
from preflab.domains.stimuli import MEDIA_TYPES, mime_type
from preflab.domains.synthetic import synthetic_domain, uniform_ball

__all__ = [
    "MEDIA_TYPES",
    "Domain",
    "DomainRegistry",
    "mime_type",
    "read_domain_file",
    "synthetic_domain",
    "uniform_ball",
    "write_domain_file",
]
