"""Generators by name, as protocols and the command line refer to them."""

from __future__ import annotations

from typing import Any

from .base import QueryGenerator
from .generators import CMAESGenerator, CMAESIGGenerator, RandomGenerator
from .infogain import InfogainGenerator

GENERATORS: dict[str, type[QueryGenerator]] = {
    cls.name: cls for cls in (CMAESIGGenerator, CMAESGenerator, InfogainGenerator, RandomGenerator)
}
ALGORITHMS: tuple[str, ...] = tuple(GENERATORS)


def make_generator(
    name: str, dim: int, k: int, seed: int | None = None, **kwargs: Any
) -> QueryGenerator:
    """Build the generator called ``name`` ("cmaes-ig", "cmaes", "infogain", "random").

    >>> gen = make_generator("cmaes-ig", dim=4, k=4, seed=0, sigma=0.5)
    >>> gen.ask().shape
    (4, 4)
    """
    try:
        cls = GENERATORS[name]
    except KeyError:
        raise ValueError(
            f"unknown algorithm {name!r}; choose one of {', '.join(ALGORITHMS)}"
        ) from None
    try:
        return cls(dim, k, seed, **kwargs)
    except TypeError as exc:
        raise ValueError(f"bad options for {name!r}: {exc}") from None
