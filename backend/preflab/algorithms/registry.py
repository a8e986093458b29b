"""Generators by name, as protocols and the command line refer to them.

This registry is the one list of algorithms: the protocol schema accepts the
names registered here and builds its optimizer settings from the generators'
declared ``options``, and the study server passes each generator exactly its
own options. A new generator needs its class and one ``register_generator``
call.
"""

from __future__ import annotations

from typing import Any

from .base import QueryGenerator
from .generators import CMAESGenerator, CMAESIGGenerator, RandomGenerator
from .infogain import InfogainGenerator
from .options import Option

GENERATORS: dict[str, type[QueryGenerator]] = {
    cls.name: cls for cls in (CMAESIGGenerator, CMAESGenerator, InfogainGenerator, RandomGenerator)
}
# The built-in generators (for parametrised tests and help texts); protocols
# accept every *registered* name, see algorithm_names().
ALGORITHMS: tuple[str, ...] = tuple(GENERATORS)


def register_generator(cls: type[QueryGenerator]) -> None:
    """Make ``cls`` available under ``cls.name`` to protocols, the server and the simulation.

    Its options must agree with any option of the same name that another
    generator already declares (one setting in a protocol means one thing).
    """
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not name:
        raise ValueError(f"{cls.__qualname__} needs a class attribute `name` (a non-empty str)")
    if name in GENERATORS and GENERATORS[name] is not cls:
        raise ValueError(f"a generator named {name!r} is already registered")
    _merge_options([*GENERATORS.values(), cls])
    GENERATORS[name] = cls


def algorithm_names() -> tuple[str, ...]:
    """Every registered generator's name, in registration order."""
    return tuple(GENERATORS)


def protocol_options() -> dict[str, Option]:
    """Every option any registered generator declares, by name, in declaration order."""
    return _merge_options(GENERATORS.values())


def _merge_options(classes: Any) -> dict[str, Option]:
    merged: dict[str, Option] = {}
    for cls in classes:
        for option in cls.options:
            known = merged.setdefault(option.name, option)
            if known != option:
                raise ValueError(
                    f"option {option.name!r} of {cls.name!r} differs from the option of the "
                    f"same name another generator declares ({known} vs {option})"
                )
    return merged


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
            f"unknown algorithm {name!r}; choose one of {', '.join(algorithm_names())}"
        ) from None
    try:
        return cls(dim, k, seed, **kwargs)
    except TypeError as exc:
        raise ValueError(f"bad options for {name!r}: {exc}") from None
