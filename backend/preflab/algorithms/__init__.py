"""The preference-learning core: beliefs, query generators, projection.

numpy only, no I/O: the study server, the simulation and the benchmarks all
call these same objects.
"""

from .base import QueryGenerator
from .belief import ParticleBelief
from .cma import CMAES
from .dataset import project_to_dataset
from .generators import CMAESGenerator, CMAESIGGenerator, RandomGenerator
from .infogain import InfogainGenerator
from .kmeans import kmeans
from .likelihood import plackett_luce_log_likelihood
from .registry import ALGORITHMS, GENERATORS, make_generator

__all__ = [
    "ALGORITHMS",
    "CMAES",
    "GENERATORS",
    "CMAESGenerator",
    "CMAESIGGenerator",
    "InfogainGenerator",
    "ParticleBelief",
    "QueryGenerator",
    "RandomGenerator",
    "kmeans",
    "make_generator",
    "plackett_luce_log_likelihood",
    "project_to_dataset",
]
