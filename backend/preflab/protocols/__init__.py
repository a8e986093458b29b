"""Study protocols: the YAML schema, its loader and counterbalancing."""

from preflab.protocols.counterbalance import (
    ConditionOrder,
    PlannedBlock,
    PlannedTrial,
    assign_condition,
    balanced_latin_square,
    condition_orders,
)
from preflab.protocols.loader import (
    LoadedProtocol,
    list_protocol_files,
    load_protocol_file,
    parse_protocol,
    resolve_protocol,
)
from preflab.protocols.schema import Protocol

__all__ = [
    "ConditionOrder",
    "LoadedProtocol",
    "PlannedBlock",
    "PlannedTrial",
    "Protocol",
    "assign_condition",
    "balanced_latin_square",
    "condition_orders",
    "list_protocol_files",
    "load_protocol_file",
    "parse_protocol",
    "resolve_protocol",
]
