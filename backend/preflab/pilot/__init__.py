"""Simulated-participant pilots: drive a study over HTTP with simulated people.

``preflab pilot`` (see :mod:`preflab.cli.pilot`) creates participants through
the researcher API and walks each through the protocol with the participant
API, as a person with a hidden reward would (:mod:`preflab.pilot.persona`);
it prints what each algorithm learnt, the latencies seen, and a check that the
export holds every acknowledged ranking exactly once. Researchers use it to
try a protocol and an analysis before recruiting anyone, and to size a server;
the reliability tests use it as their load generator.
"""

from preflab.pilot.http import LatencyLog, PilotError
from preflab.pilot.persona import Persona
from preflab.pilot.records import PilotConfig, PilotResult
from preflab.pilot.runner import PilotRun, run_pilot
from preflab.pilot.summary import format_summary, summarise

__all__ = [
    "LatencyLog",
    "Persona",
    "PilotConfig",
    "PilotError",
    "PilotResult",
    "PilotRun",
    "format_summary",
    "run_pilot",
    "summarise",
]
