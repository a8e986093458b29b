"""Helpers of the reliability tests: protocols, study creation, pilot settings, a proxy.

(A module of its own, not conftest.py, so that test modules can import it by
a name no other test folder uses.)
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from factories import ADMIN_TOKEN, free_port

BLOSSOM = "blossom-gesture"
BLOSSOM_ITEMS = 1500


def single_trial_protocol(
    *,
    name: str = "load",
    algorithm: str = "cmaes-ig",
    iterations: int = 10,
    domain: str = BLOSSOM,
    variant: str = "happy",
    n_particles: int = 10000,
) -> str:
    """One block, one trial of ``iterations`` rankings (k = 3), nothing else: the load shape."""
    return f"""\
name: {name}
title: Reliability {name}
consent: {{title: Consent, text: Simulated participants only.}}
instructions: {{title: Instructions, text: Rank the gestures.}}
optimizer: {{k: 3, n_particles: {n_particles}, rationality: 10.0}}
trials: {{min_iterations: {iterations}, max_iterations: {iterations}}}
blocks:
  - name: social
    title: Social
    domain: {domain}
    algorithms: [{algorithm}]
    variants: [{variant}]
"""


def two_trial_protocol(*, min_iterations: int = 3, max_iterations: int = 6) -> str:
    """One block of two trials (cmaes-ig, cmaes) with a questionnaire and a block ranking."""
    return f"""\
name: two-trials
title: Reliability two trials
consent: {{title: Consent, text: Simulated participants only.}}
instructions: {{title: Instructions, text: Rank the gestures.}}
optimizer: {{k: 3, n_particles: 4000, rationality: 10.0}}
trials: {{min_iterations: {min_iterations}, max_iterations: {max_iterations}}}
blocks:
  - name: social
    title: Social
    domain: {BLOSSOM}
    algorithms: [cmaes-ig, cmaes]
    variants: [happy, sad]
questionnaire:
  scale: {{min: 0, max: 8, labels: {{0: disagree, 8: agree}}}}
  items:
    - {{id: ba1, construct: BA, text: It adapted to me.}}
    - {{id: eou1, construct: EOU, text: It was easy to teach.}}
completion: {{message: Done., code: REL-OK}}
"""


def create_study(url: str, protocol: str) -> dict[str, Any]:
    import httpx

    r = httpx.post(
        f"{url}/api/v1/studies",
        json={"protocol": protocol},
        headers={"Authorization": f"Bearer {ADMIN_TOKEN}"},
        timeout=60,
    )
    assert r.status_code == 201, r.text
    return dict(r.json())


def pilot_config(url: str, study_id: int, **kwargs: Any) -> Any:
    from preflab.pilot import PilotConfig

    kwargs.setdefault("into_study", True)  # these tests check the study they pilot
    return PilotConfig(url=url, study_id=study_id, researcher_token=ADMIN_TOKEN, **kwargs)


class Alternator:
    """A minimal HTTP reverse proxy (ASGI) sending each request to the next upstream in turn.

    Two server processes "behind one address", as a load balancer with
    round-robin would put them: consecutive requests of one participant land
    on different processes. ``counts`` tells how many requests each received.
    """

    HOP_BY_HOP = frozenset(
        {"connection", "keep-alive", "transfer-encoding", "content-length", "host", "upgrade"}
    )

    def __init__(self, upstreams: list[str]) -> None:
        self.upstreams = upstreams
        self.counts = [0] * len(upstreams)
        self._next = 0
        self._client: Any = None

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        import httpx

        if scope["type"] == "lifespan":
            while True:
                message = await receive()
                if message["type"] == "lifespan.startup":
                    self._client = httpx.AsyncClient(timeout=120)
                    await send({"type": "lifespan.startup.complete"})
                else:
                    await self._client.aclose()
                    await send({"type": "lifespan.shutdown.complete"})
                    return
        body = b""
        while True:
            message = await receive()
            body += message.get("body", b"")
            if not message.get("more_body"):
                break
        index = self._next % len(self.upstreams)
        self._next += 1
        self.counts[index] += 1
        target = self.upstreams[index] + scope["raw_path"].decode("latin-1")
        if scope.get("query_string"):
            target += "?" + scope["query_string"].decode("latin-1")
        headers = [
            (k.decode("latin-1"), v.decode("latin-1"))
            for k, v in scope["headers"]
            if k.decode("latin-1").lower() not in self.HOP_BY_HOP
        ]
        upstream = await self._client.request(
            scope["method"], target, headers=headers, content=body
        )
        out = [
            (k.encode("latin-1"), v.encode("latin-1"))
            for k, v in upstream.headers.items()
            if k.lower() not in self.HOP_BY_HOP | {"content-encoding"}
        ]
        out.append((b"content-length", str(len(upstream.content)).encode()))
        await send({"type": "http.response.start", "status": upstream.status_code, "headers": out})
        await send({"type": "http.response.body", "body": upstream.content})


@contextmanager
def serve_asgi(app: Any) -> Iterator[str]:
    """Any ASGI app served by uvicorn on a free loopback port in a thread; yields its URL."""
    import uvicorn

    port = free_port()
    server = uvicorn.Server(
        uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", lifespan="on")
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("uvicorn did not start")
        time.sleep(0.02)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=30)


def post_all_at_once(
    url: str, path: str, bodies: list[dict[str, Any]], headers: dict[str, str]
) -> list[Any]:
    """POST each body from its own thread and connection, released together by a barrier."""
    import httpx

    results: list[Any] = [None] * len(bodies)
    barrier = threading.Barrier(len(bodies))

    def send(i: int) -> None:
        with httpx.Client(base_url=url, timeout=120) as client:
            barrier.wait()
            results[i] = client.post(path, json=bodies[i], headers=headers)

    threads = [threading.Thread(target=send, args=(i,)) for i in range(len(bodies))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return results
