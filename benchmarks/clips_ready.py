"""Clips ready before the click: time from a ranking's acknowledgement to the next clips playing.

One real browser (Debian's Chromium, driven by Playwright) takes part in a
study of one CMA-ES-IG trial of ``--iterations`` rankings on the Blossom
gesture domain (the shipped study protocol's optimizer settings), while
``--participants`` simulated participants (``preflab pilot`` over HTTP, at a
study's pace: ``--think-ms`` before each action, each clip downloaded
before it is played) take part in the same study on the same server. The
browser ranks each query as soon as its clips are in, and measures with the
page's performance marks the time from ``preflab:ranking-acknowledged`` (the
ranking's answer arrived) to ``canplaythrough`` of each of the next query's
clips (a ``<video>`` fed the loaded file); a query is ready when all of its
clips are. Runs, each on a fresh server and database:

- ``cold``: an empty clip cache, no pre-rendering (``PREFLAB_CLIP_PRERENDER=false``):
  only the live path (the k clips queued in the ranking's own wake);
- ``cold+idle``: an empty cache with the study's idle pre-render running
  behind (it must not slow the live path);
- ``warm``: the cache holds the study's clips (pre-rendered with ``preflab
  clips prerender`` into ``--warm-cache``, reused across runs).

``--mode demo`` measures ``make serve``'s demo instead: a fresh server with
an empty cache creates the robot demo study; for each of its three
participants the browser reads the consent and the instructions for
``--read-s`` seconds each, then at once plays the first candidate, and the
figure is the time from the ranking screen appearing (``preflab:query-shown``)
to its robot clip playing (the viewer's ``playing``).

    .venv/bin/python benchmarks/clips_ready.py                  # cold, cold+idle, warm; 50 active
    .venv/bin/python benchmarks/clips_ready.py --runs cold --participants 0
    .venv/bin/python benchmarks/clips_ready.py --mode demo
    .venv/bin/python benchmarks/clips_ready.py --out benchmarks/results/clips_ready.md

Needs the robot domain files in ``var/domains`` (``make robot-domains``) and
the built front end (``frontend/dist``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import secrets
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ADMIN = "clips-ready-" + secrets.token_urlsafe(32)
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run",
]  # fmt: skip
STUDY_PROTOCOL = ROOT / "study_protocols" / "dennler2025-handover-gesture.yaml"
PROTOCOL = """\
name: clips-ready
title: Clips ready benchmark
consent: {{title: Consent, text: Clip readiness.}}
instructions: {{title: Instructions, text: Clip readiness.}}
optimizer: {optimizer}
trials: {{min_iterations: {iterations}, max_iterations: {iterations}}}
blocks:
  - {{name: social, title: Social, domain: blossom-gesture, algorithms: [cmaes-ig],
      variants: [happy]}}
"""

# Watches the page's marks: every clip the app has loaded is fed to a <video>, and the
# moment it can play through is recorded with the acknowledgements before it.
MEASURE = """
window.__clips = {acks: [], playable: {}, shown: []};
new PerformanceObserver((list) => {
  for (const e of list.getEntries()) {
    if (e.name === "preflab:ranking-acknowledged") {
      window.__clips.acks.push({t: e.startTime, query_id: e.detail && e.detail.query_id});
    } else if (e.name === "preflab:query-shown") {
      window.__clips.shown.push({t: e.startTime, query_id: e.detail && e.detail.query_id});
    } else if (e.name === "preflab:clip-loaded") {
      const url = e.detail.url;
      const video = document.createElement("video");
      video.muted = true;
      video.preload = "auto";
      video.addEventListener("canplaythrough", () => {
        if (!(url in window.__clips.playable)) window.__clips.playable[url] = performance.now();
        video.removeAttribute("src");
        video.load();
      }, {once: true});
      video.src = e.detail.object_url;
    }
  }
}).observe({type: "mark", buffered: true});
"""


def optimizer_settings() -> dict[str, Any]:
    import yaml

    return dict(yaml.safe_load(STUDY_PROTOCOL.read_text(encoding="utf-8"))["optimizer"])


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def start_server(workdir: Path, *, cache: Path | None, prerender: bool, domains: Path) -> Any:
    from preflab.pilot.local import LocalServer

    env = {
        "PREFLAB_FRONTEND_DIST": str(ROOT / "frontend" / "dist"),
        "PREFLAB_CLIP_PRERENDER": "true" if prerender else "false",
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
    }
    if cache is not None:
        env["PREFLAB_CLIP_CACHE_DIR"] = str(cache)
    server = LocalServer(
        database_url=f"sqlite:///{workdir / 'bench.db'}",
        workdir=workdir,
        admin_token=ADMIN,
        domains_dir=domains,
        protocols_dir=ROOT / "study_protocols",
        clips=True,
        env=env,
    )
    return server.start(timeout=120)


def admin(server: Any) -> httpx.Client:
    return httpx.Client(
        base_url=server.url, headers={"Authorization": f"Bearer {ADMIN}"}, timeout=120
    )


def participant_links(server: Any, study_id: int, n: int) -> list[dict[str, Any]]:
    with admin(server) as a:
        r = a.post(f"/api/v1/studies/{study_id}/participants", json={"count": n})
        r.raise_for_status()
        return list(r.json())


def launch(playwright: Any) -> Any:
    return playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)


def candidate_urls(server: Any, token: str) -> tuple[str, list[str]]:
    doc = httpx.get(
        f"{server.url}/api/v1/session", headers={"X-Participant-Token": token}, timeout=60
    ).json()
    query = doc["query"]
    return query["id"], [c["clip_url"] for c in query["candidates"]]


def consent_and_instructions(page: Any, read_s: float = 0.0) -> None:
    page.wait_for_selector('main[data-step="consent"]', timeout=60_000)
    time.sleep(read_s)
    page.get_by_test_id("consent-agree").click()
    page.wait_for_selector('main[data-step="instructions"]', timeout=60_000)
    time.sleep(read_s)
    page.get_by_test_id("instructions-done").click()
    page.wait_for_selector('main[data-step="ranking"]', timeout=60_000)


def rank_when_ready(page: Any) -> str:
    """Rank the shown query by keyboard once every clip is in; returns its id."""
    main = page.locator('main[data-step="ranking"]')
    query_id = main.get_attribute("data-query-id") or ""
    page.wait_for_function(
        """() => [...document.querySelectorAll('[data-testid="candidate"]')]
            .every(b => b.dataset.rankable === 'true')""",
        timeout=300_000,
    )
    ids = page.locator('[data-testid="candidate"]').evaluate_all(
        "els => els.map(e => e.dataset.candidateId)"
    )
    for position, cid in enumerate(ids):
        page.locator(f'[data-box-main="{cid}"]').focus()
        page.keyboard.press(str(position + 1))
    page.get_by_test_id("submit").click()
    page.wait_for_function(
        """old => { const m = document.querySelector('main[data-step]');
            return m && (m.dataset.step !== 'ranking' || m.dataset.queryId !== old); }""",
        arg=query_id,
        timeout=300_000,
    )
    return query_id


def browser_session(server: Any, study_id: int, iterations: int, n_sessions: int) -> list[dict]:
    """The browser's rankings: per acknowledged ranking, the next query's clips' readiness."""
    from playwright.sync_api import sync_playwright

    samples: list[dict] = []
    with sync_playwright() as pw:
        browser = launch(pw)
        try:
            for person in participant_links(server, study_id, n_sessions):
                context = browser.new_context(viewport={"width": 1280, "height": 1000})
                context.add_init_script(MEASURE)
                page = context.new_page()
                page.goto(f"{server.url}/p/{person['token']}")
                consent_and_instructions(page)
                for _ in range(iterations - 1):
                    rank_when_ready(page)
                    page.wait_for_selector('main[data-step="ranking"]', timeout=60_000)
                    query_id, urls = candidate_urls(server, person["token"])
                    page.wait_for_function(
                        "urls => urls.every(u => u in window.__clips.playable)",
                        arg=urls,
                        timeout=300_000,
                    )
                    clips = page.evaluate("() => window.__clips")
                    ack = clips["acks"][-1]["t"]
                    times = [max(0.0, clips["playable"][u] - ack) for u in urls]
                    samples.append({"query_id": query_id, "clip_ms": times})
                context.close()
        finally:
            browser.close()
    return samples


def start_pilot(server: Any, study_id: int, n: int, think_ms: float) -> subprocess.Popen[bytes]:
    cmd = [
        sys.executable, "-m", "preflab.cli", "pilot", "--url", server.url,
        "--study", str(study_id), "--participants", str(n), "--concurrency", str(n),
        "--noise", "plackett-luce", "--finish", "never", "--think-ms", str(think_ms),
        "--fetch-clips", "--into-study", "--token", ADMIN, "--timeout", "300",
    ]  # fmt: skip
    return subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )


def stop(process: subprocess.Popen[bytes]) -> None:
    if process.poll() is None:
        os.killpg(process.pid, 15)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, 9)
            process.wait()


def warm_cache(cache: Path, domains: Path) -> float:
    """Pre-render the study's clips into ``cache`` (kept between runs); seconds it took."""
    started = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "preflab.cli", "clips", "prerender", "--domain", "blossom-gesture",
         "--variant", "happy", "--jobs", "2", "--domains-dir", str(domains),
         "--cache-dir", str(cache)],
        check=True, stdout=subprocess.DEVNULL,
    )  # fmt: skip
    return time.perf_counter() - started


def one_run(args: argparse.Namespace, run: str, domains: Path, scratch: Path) -> dict[str, Any]:
    workdir = scratch / run.replace("+", "-")
    workdir.mkdir(parents=True)
    cache = args.warm_cache if run == "warm" else workdir / "clips"
    server = start_server(workdir, cache=cache, prerender=run != "cold", domains=domains)
    load_before = os.getloadavg()[0]
    pilot = None
    try:
        with admin(server) as a:
            protocol = PROTOCOL.format(
                optimizer=json.dumps(optimizer_settings()), iterations=args.iterations
            )
            r = a.post("/api/v1/studies", json={"protocol": protocol})
            r.raise_for_status()
            study_id = r.json()["id"]
        if args.participants:
            pilot = start_pilot(server, study_id, args.participants, args.think_ms)
            time.sleep(args.ramp_s)  # everyone has started and is on their first queries
        samples = browser_session(server, study_id, args.iterations, args.sessions)
        with admin(server) as a:
            health = a.get("/api/v1/health").json()
    finally:
        if pilot is not None:
            stop(pilot)
        server.stop()
    per_clip = [t for s in samples for t in s["clip_ms"]]
    per_query = [max(s["clip_ms"]) for s in samples]
    return {
        "run": run,
        "participants": args.participants,
        "queries": len(samples),
        "clip_p50": percentile(per_clip, 50),
        "clip_p95": percentile(per_clip, 95),
        "query_p50": percentile(per_query, 50),
        "query_p95": percentile(per_query, 95),
        "query_max": max(per_query, default=float("nan")),
        "within_1500": sum(t <= 1500 for t in per_query),
        "load": f"{load_before:.1f} / {os.getloadavg()[0]:.1f}",
        "clips": health.get("clips"),
    }


def demo(args: argparse.Namespace, domains: Path, scratch: Path) -> list[dict[str, Any]]:
    """``make serve``'s first run: the demo study on an empty cache, its three participants."""
    from playwright.sync_api import sync_playwright

    workdir = scratch / "demo"
    workdir.mkdir()
    server = start_server(workdir, cache=workdir / "clips", prerender=True, domains=domains)
    rows = []
    try:
        with admin(server) as a:
            r = a.post("/api/v1/studies", json={"protocol": "robot-demo"})
            r.raise_for_status()
            study_id = r.json()["id"]
        people = participant_links(server, study_id, 3)
        with sync_playwright() as pw:
            browser = launch(pw)
            try:
                for person in people:
                    context = browser.new_context(viewport={"width": 1280, "height": 1000})
                    context.add_init_script(MEASURE)
                    page = context.new_page()
                    page.goto(f"{server.url}/p/{person['token']}")
                    consent_and_instructions(page, args.read_s)
                    page.evaluate(
                        """() => { window.__playing = null;
                            document.addEventListener('playing', () => {
                              if (window.__playing === null) window.__playing = performance.now();
                            }, true); }"""
                    )
                    first = page.locator('[data-testid="candidate"] .box-main').first
                    first.click()
                    page.wait_for_function("() => window.__playing !== null", timeout=120_000)
                    shown = page.evaluate("() => window.__clips.shown[0].t")
                    playing = page.evaluate("() => window.__playing")
                    domain = page.evaluate(
                        "() => document.querySelector('[data-testid=viewer]').dataset.stimulus"
                    )
                    rows.append(
                        {
                            "participant": person["label"],
                            "stimulus": domain,
                            "first_clip_ms": playing - shown,
                        }
                    )
                    context.close()
            finally:
                browser.close()
    finally:
        server.stop()
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mode", choices=["ranking", "demo"], default="ranking")
    parser.add_argument("--runs", default="cold,cold+idle,warm")
    parser.add_argument("--participants", type=int, default=50, help="simulated, over HTTP")
    parser.add_argument("--think-ms", type=float, default=3000.0, help="their mean pause")
    parser.add_argument("--ramp-s", type=float, default=20.0)
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--sessions", type=int, default=3, help="browser sessions per run")
    parser.add_argument("--read-s", type=float, default=4.0, help="demo: seconds per page")
    parser.add_argument("--warm-cache", type=Path, default=ROOT / "var" / "bench-warm-clips")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()

    domains = ROOT / "var" / "domains"
    for name in ("blossom-gesture", "jaco-handover"):
        if not (domains / f"{name}.npz").is_file():
            print(f"missing {domains / name}.npz: run `make robot-domains` first", file=sys.stderr)
            return 2
    if not (ROOT / "frontend" / "dist" / "index.html").is_file():
        print("the front end is not built: `make frontend`", file=sys.stderr)
        return 2
    lines = [
        f"# Clips ready ({args.mode})",
        "",
        f"{platform.node()}: {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}",
        "",
    ]
    with tempfile.TemporaryDirectory(prefix="clips-ready-") as tmp:
        scratch = Path(tmp)
        if args.mode == "demo":
            rows = demo(args, domains, scratch)
            lines += [
                f"Demo study (robot-demo) on an empty clip cache; {args.read_s:g} s on the "
                "consent and on the instructions each, then the first candidate played at "
                "once. Time from the ranking screen to its clip playing:",
                "",
                "| participant | stimulus | first clip playing, ms |",
                "|---|---|---|",
            ]
            lines += [
                f"| {r['participant']} | {r['stimulus']} | {r['first_clip_ms']:.0f} |" for r in rows
            ]
        else:
            runs = [r.strip() for r in args.runs.split(",") if r.strip()]
            if "warm" in runs:
                done = len(list(args.warm_cache.glob("blossom-gesture/*.mp4")))
                seconds = warm_cache(args.warm_cache, domains)
                lines += [
                    f"Warm cache: {args.warm_cache} ({done} clips before, filled in "
                    f"{seconds:.0f} s).",
                    "",
                ]
            lines += [
                f"One browser plus {args.participants} simulated participants (think "
                f"{args.think_ms:g} ms mean before each action, clips fetched before playing), "
                f"one CMA-ES-IG trial of {args.iterations} rankings on blossom-gesture; "
                f"{args.sessions} browser sessions per run. Time from the ranking's "
                "acknowledgement to canplaythrough of the next query's clips (a query: the "
                "last of its 3).",
                "",
                "| run | simulated | queries | clip p50 ms | clip p95 ms | query p50 ms | "
                "query p95 ms | query max ms | queries ≤ 1.5 s | load avg before / after |",
                "|---|---|---|---|---|---|---|---|---|---|",
            ]
            for run in runs:
                row = one_run(args, run, domains, scratch)
                lines.append(
                    f"| {row['run']} | {row['participants']} | {row['queries']} | "
                    f"{row['clip_p50']:.0f} | {row['clip_p95']:.0f} | {row['query_p50']:.0f} | "
                    f"{row['query_p95']:.0f} | {row['query_max']:.0f} | "
                    f"{row['within_1500']}/{row['queries']} | {row['load']} |"
                )
                print(lines[-1], flush=True)
        shutil.rmtree(scratch, ignore_errors=True)
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
