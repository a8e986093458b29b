"""Field types shared by the request schemas: bounded, so no input can overflow a column."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, StrictInt, StrictStr, StringConstraints

# Printable text: no control characters (NUL, tab, newline, ...).
NO_CONTROL = r"^[^\x00-\x1f\x7f]*$"

# Ids the server hands out (candidates, queries, trials, questionnaire items).
Id = Annotated[StrictStr, StringConstraints(min_length=1, max_length=64, pattern=NO_CONTROL)]
Label = Annotated[StrictStr, StringConstraints(min_length=1, max_length=100, pattern=NO_CONTROL)]
Name = Annotated[StrictStr, StringConstraints(min_length=1, max_length=200, pattern=NO_CONTROL)]
EventId = Annotated[StrictStr, StringConstraints(min_length=1, max_length=100, pattern=NO_CONTROL)]
PlayCount = Annotated[StrictInt, Field(ge=0, le=1_000_000)]
Milliseconds = Annotated[StrictInt, Field(ge=0, le=10_000_000_000)]  # about 115 days
TrajectoryId = Annotated[StrictInt, Field(ge=0, le=2**31 - 1)]
Answer = Annotated[StrictInt, Field(ge=-1_000_000, le=1_000_000)]
