"""The registry is the one list of algorithms: what it holds, protocols and the server accept."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import pytest
from factories import Researcher, app_client, make_settings, protocol_yaml, start_participant

from preflab.algorithms import registry
from preflab.algorithms.base import QueryGenerator
from preflab.algorithms.belief import ParticleBelief
from preflab.algorithms.options import BOUNDS, SIGMA, Option
from preflab.errors import ProtocolError
from preflab.protocols import parse_protocol
from preflab.protocols.schema import Optimizer


class _Spread(QueryGenerator):
    """A test generator: k points spread on a circle of radius sigma around the origin."""

    name: ClassVar[str] = "test-spread"
    options: ClassVar[tuple[Option, ...]] = (SIGMA, BOUNDS)
    told: ClassVar[list[list[int]]] = []

    def __init__(
        self,
        dim: int,
        k: int,
        seed: int | None = None,
        *,
        sigma: float = 0.5,
        bounds: tuple[float, float] = (-1.0, 1.0),
    ) -> None:
        super().__init__(dim, k, seed, bounds)
        self.sigma = sigma

    def ask(self, belief: ParticleBelief | None = None) -> Any:
        angles = 2 * np.pi * np.arange(self.k) / self.k + self.rng.uniform(0, 2 * np.pi)
        q = np.zeros((self.k, self.dim))
        q[:, 0], q[:, 1] = self.sigma * np.cos(angles), self.sigma * np.sin(angles)
        return self.clip(q)

    def tell(self, query: Any, ranking: Any) -> None:
        _, r = self.check_told(query, ranking)
        _Spread.told.append(r.tolist())


@pytest.fixture
def spread_registered(monkeypatch: pytest.MonkeyPatch) -> type[_Spread]:
    monkeypatch.setitem(registry.GENERATORS, _Spread.name, _Spread)
    _Spread.told.clear()
    return _Spread


def _protocol(algorithms: list[str]) -> str:
    blocks = [
        {
            "name": "b1",
            "domain": "synthetic-d4",
            "algorithms": algorithms,
            "variants": [f"v{i}" for i in range(len(algorithms))],
        }
    ]
    return protocol_yaml(blocks=blocks, questionnaire=False, block_ranking=False)


def test_unregistered_name_is_refused_with_the_registered_ones() -> None:
    with pytest.raises(ProtocolError, match=r"unknown algorithm 'test-spread'.*cmaes-ig") as info:
        parse_protocol(_protocol(["test-spread"]), source="test.yaml")
    assert "cmaes" in str(info.value)


def test_a_generator_added_through_the_registry_runs_a_study(
    spread_registered: type[_Spread], tmp_path: Any, sqlite_database_url: str
) -> None:
    protocol = parse_protocol(_protocol(["test-spread", "cmaes"]), source="test.yaml")
    assert protocol.blocks[0].algorithms == ["test-spread", "cmaes"]
    # It receives exactly the options it declares, from the protocol's settings.
    assert protocol.optimizer.generator_options("test-spread") == {
        "sigma": 0.5,
        "bounds": (-1.0, 1.0),
    }
    with app_client(make_settings(sqlite_database_url, tmp_path)) as client:
        researcher = Researcher(client)
        study = researcher.create_study(_protocol(["test-spread", "cmaes"]))
        # Creating the study ran its dry run: two rankings of a simulated trial.
        assert len(spread_registered.told) == 2
        spread_registered.told.clear()
        (created,) = researcher.add_participants(study["id"], count=1)
        p = start_participant(client, created["token"])
        p.complete()
    trials = researcher.export_rows(study["id"], "trials")
    assert sorted(t["algorithm"] for t in trials) == ["cmaes", "test-spread"]
    assert len(spread_registered.told) == 3  # max_iterations rankings reached the generator


def test_options_are_declared_once_and_become_protocol_settings() -> None:
    declared = registry.protocol_options()
    assert set(declared) >= {"sigma", "n_samples", "bounds"}
    for name, option in declared.items():
        field = Optimizer.model_fields[name]
        assert field.default == option.default and field.description == option.description


def test_register_generator_refuses_a_conflicting_option() -> None:
    clash = Option("sigma", "float", 2.0, "something else", gt=0.0)

    class Clash(_Spread):
        name: ClassVar[str] = "test-clash"
        options: ClassVar[tuple[Option, ...]] = (clash,)

    with pytest.raises(ValueError, match="option 'sigma' of 'test-clash' differs"):
        registry.register_generator(Clash)
    assert "test-clash" not in registry.GENERATORS
