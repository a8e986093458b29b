"""What a pilot run shows: learning per algorithm, latencies, and a check of the export.

The learning figures compare the server's own estimates (read back from the
study's export, as an analysis would) with each simulated person's hidden
reward vector omega*:

* **final alignment**: cos(belief mean after the trial's last ranking, omega*),
  the paper's alignment metric;
* **predicted-best percentile**: where the server's predicted best item ranks
  within the domain under omega* (1 = the person's true favourite item);
* **query quality by iteration**: mean over a query's items of
  cos(item, omega*), the paper's quality metric, for the query shown at each
  iteration.

The data check holds the export against what the server acknowledged: every
ranking answered with 200 must be stored exactly once, as sent.
"""

from __future__ import annotations

import json
from collections import defaultdict
from typing import Any

import numpy as np

from preflab.pilot.persona import Persona, percentiles
from preflab.pilot.records import PilotResult
from preflab.pilot.runner import export_rows
from preflab.simulation.metrics import alignment, quality


def _mean_se(values: list[float]) -> dict[str, Any]:
    a = np.asarray(values, dtype=np.float64)
    if a.size == 0:
        return {"mean": None, "se": None, "n": 0}
    se = float(a.std(ddof=1) / np.sqrt(a.size)) if a.size > 1 else None
    return {"mean": float(a.mean()), "se": se, "n": int(a.size)}


def summarise(result: PilotResult) -> dict[str, Any]:
    """The summary as a JSON-serialisable dict (printed by :func:`format_summary`)."""
    cfg = result.config
    people = {p.id: p for p in result.participants if p.token}  # enrolled (not turned away)
    tables = {
        name: [
            r
            for r in export_rows(cfg.url, cfg.researcher_token, cfg.study_id, name)
            if int(r["participant_id"]) in people
        ]
        for name in ("participants", "trials", "queries", "rankings")
    }
    personas = {pid: Persona(seed=cfg.seed, number=p.number) for pid, p in people.items()}

    def omega(row: dict[str, str]) -> np.ndarray:
        features = result.domains[row["domain"]]
        return personas[int(row["participant_id"])].omega(
            row["domain"], row["variant"], features.shape[1]
        )

    trials = {r["trial_id"]: r for r in tables["trials"]}
    per_alg: dict[str, dict[str, Any]] = defaultdict(
        lambda: {"trials": 0, "rankings": [], "alignment": [], "best_pct": [], "quality": {}}
    )
    for t in trials.values():
        if t["status"] == "pending":
            continue
        acc = per_alg[t["algorithm"]]
        acc["trials"] += 1
        acc["rankings"].append(int(t["n_rankings"]))
        w = omega(t)
        features = result.domains[t["domain"]]
        if int(t["n_rankings"]) > 0 and t["belief_mean"]:
            acc["alignment"].append(alignment(np.asarray(json.loads(t["belief_mean"])), w))
        if t["predicted_best"] != "":
            best = features[int(t["predicted_best"])]
            acc["best_pct"].append(float(percentiles(features @ w, np.array([best @ w]))[0]))

    shown: dict[tuple[str, int], list[list[float]]] = defaultdict(list)
    for q in tables["queries"]:
        shown[(q["trial_id"], int(q["iteration"]))].append(json.loads(q["features"]))
    by_iteration: dict[str, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for (trial_id, iteration), items in shown.items():
        t = trials[trial_id]
        by_iteration[t["algorithm"]][iteration].append(quality(np.asarray(items), omega(t)))

    algorithms = []
    for name in sorted(per_alg):
        acc = per_alg[name]
        algorithms.append(
            {
                "algorithm": name,
                "trials": acc["trials"],
                "mean_rankings": float(np.mean(acc["rankings"])) if acc["rankings"] else 0.0,
                "final_alignment": _mean_se(acc["alignment"]),
                "predicted_best_percentile": _mean_se(acc["best_pct"]),
                "quality_by_iteration": [
                    {"iteration": i, **_mean_se(v)} for i, v in sorted(by_iteration[name].items())
                ],
            }
        )

    outcomes: dict[str, int] = defaultdict(int)
    balance: dict[str, dict[str, int]] = {
        c["key"]: {"completed": 0, "active": 0, "dropped": 0}
        for c in result.study.get("conditions", [])
    }
    for r in tables["participants"]:
        outcome = r.get("outcome") or "active"
        outcomes[outcome] += 1
        kind = outcome if outcome in ("completed", "active") else "dropped"
        balance.setdefault(r["condition_key"], {"completed": 0, "active": 0, "dropped": 0})
        balance[r["condition_key"]][kind] += 1

    return {
        "study_id": cfg.study_id,
        "copied_from": cfg.copied_from,
        "protocol": result.study.get("protocol_name"),
        "participants": len(result.participants),
        "entry": "public link" if cfg.public_link else "researcher links",
        "abandon": cfg.abandon,
        "fail_checks": cfg.fail_checks,
        "turned_away": sum(1 for p in result.participants if p.turned_away),
        "abandoned": sum(1 for p in result.participants if p.abandoned),
        "outcomes": dict(sorted(outcomes.items())),
        "balance": [{"condition": k, **v} for k, v in balance.items()],
        "completed": sum(1 for p in result.participants if p.done),
        "exported_as_simulated": sum(
            1 for r in tables["participants"] if r.get("simulated") == "true"
        ),
        "concurrency": cfg.concurrency,
        "noise": cfg.noise,
        "rationality": cfg.rationality,
        "seed": cfg.seed,
        "wall_s": result.wall_s,
        "stopped": result.stopped,
        "errors": result.errors,
        "actions": {
            "rankings": result.n_acked,
            "plays": sum(p.plays for p in result.participants),
            "favorites": sum(p.favorites for p in result.participants),
            "predicted_best_views": sum(p.predicted_best_views for p in result.participants),
            "trials_finished_early": sum(p.finished_trials for p in result.participants),
        },
        "algorithms": algorithms,
        "latency": result.latencies.table(),
        "data_check": check_rankings(result, tables["rankings"]),
    }


def check_rankings(result: PilotResult, ranking_rows: list[dict[str, str]]) -> dict[str, Any]:
    """Every acknowledged ranking stored exactly once, as sent (from the rankings export)."""
    stored: dict[tuple[int, str], dict[str, list[dict[str, str]]]] = defaultdict(
        lambda: defaultdict(list)
    )
    for r in ranking_rows:
        stored[(int(r["participant_id"]), r["client_event_id"])][r["response_id"]].append(r)
    missing, duplicated, changed = [], [], []
    acked_keys = set()
    for p in result.participants:
        for a in p.acked:
            key = (p.id, a.client_event_id)
            acked_keys.add(key)
            responses = stored.get(key, {})
            if not responses:
                missing.append(a.client_event_id)
                continue
            if len(responses) > 1:
                duplicated.append(a.client_event_id)
            rows = sorted(next(iter(responses.values())), key=lambda r: int(r["rank"]))
            if [r["candidate_id"] for r in rows] != a.ranking or rows[0]["query_id"] != a.query_id:
                changed.append(a.client_event_id)
    unacknowledged = [k[1] for k in stored if k not in acked_keys]
    return {
        "acknowledged": sum(len(p.acked) for p in result.participants),
        "stored_once": sum(len(p.acked) for p in result.participants)
        - len(missing)
        - len(duplicated),
        "missing": missing,
        "duplicated": duplicated,
        "changed": changed,
        "stored_unacknowledged": unacknowledged,
        "ok": not (missing or duplicated or changed),
    }


def _fmt(stat: dict[str, Any], digits: int = 2) -> str:
    if stat["mean"] is None:
        return "-"
    se = "" if stat["se"] is None else f" ± {stat['se']:.{digits}f}"
    return f"{stat['mean']:.{digits}f}{se}"


def format_summary(summary: dict[str, Any]) -> str:
    """The summary as plain text (tables in Markdown, so they paste into notes)."""
    s = summary
    where = (
        f"study {s['study_id']}, a copy of study {s['copied_from']} (which is untouched)"
        if s.get("copied_from")
        else f"study {s['study_id']}"
    )
    lines = [
        f"Pilot of {where} ({s['protocol']}): {s['participants']} simulated "
        f"participants, {s['concurrency']} at a time, noise {s['noise']}"
        + (f" (rationality {s['rationality']:g})" if s["noise"] == "plackett-luce" else "")
        + f", seed {s['seed']}",
        f"completed {s['completed']} of {s['participants']} in {s['wall_s']:.1f} s; "
        f"{len(s['errors'])} errors" + ("; stopped early" if s["stopped"] else ""),
        "actions: " + ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in s["actions"].items()),
        f"entry: {s['entry']}; {s['abandon']:.0%} set to abandon, {s['fail_checks']:.0%} "
        f"careless; {s['abandoned']} abandoned, {s['turned_away']} found no place; outcomes: "
        + ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in s["outcomes"].items()),
        "",
        "| condition order | completed | active | dropped |",
        "|---|---:|---:|---:|",
        *(
            f"| {b['condition']} | {b['completed']} | {b['active']} | {b['dropped']} |"
            for b in s["balance"]
        ),
        "",
        "| algorithm | trials | rankings per trial | final alignment | predicted-best percentile |",
        "|---|---:|---:|---:|---:|",
    ]
    for a in s["algorithms"]:
        lines.append(
            f"| {a['algorithm']} | {a['trials']} | {a['mean_rankings']:.1f} | "
            f"{_fmt(a['final_alignment'])} | {_fmt(a['predicted_best_percentile'])} |"
        )
    names = [a["algorithm"] for a in s["algorithms"]]
    iterations = sorted(
        {q["iteration"] for a in s["algorithms"] for q in a["quality_by_iteration"]}
    )
    if iterations:
        lines += [
            "",
            "Mean query quality, mean cos(item, omega*), by iteration (mean ± se over trials):",
            "",
            "| iteration | " + " | ".join(names) + " |",
            "|---:|" + "---:|" * len(names),
        ]
        for i in iterations:
            cells = []
            for a in s["algorithms"]:
                q = next((q for q in a["quality_by_iteration"] if q["iteration"] == i), None)
                cells.append("-" if q is None else f"{_fmt(q)} (n={q['n']})")
            lines.append(f"| {i} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Latency per endpoint, round trip in ms:",
        "",
        "| endpoint | n | p50 | p95 | p99 | max | statuses |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for row in s["latency"]:
        statuses = ", ".join(f"{k}: {v}" for k, v in row["statuses"].items())
        if row["transport_errors"]:
            statuses += f", connection failures: {row['transport_errors']}"
        lines.append(
            f"| {row['endpoint']} | {row['n']} | {row['p50_ms']:.1f} | {row['p95_ms']:.1f} | "
            f"{row['p99_ms']:.1f} | {row['max_ms']:.1f} | {statuses} |"
        )
    dc = s["data_check"]
    lines += [
        "",
        f"Data check: {dc['acknowledged']} rankings acknowledged, {dc['stored_once']} stored "
        f"exactly once; {len(dc['missing'])} missing, {len(dc['duplicated'])} duplicated, "
        f"{len(dc['changed'])} stored differently, {len(dc['stored_unacknowledged'])} stored "
        f"without an acknowledgement; {s['exported_as_simulated']} participants exported as "
        "simulated.",
    ]
    for e in s["errors"][:10]:
        lines.append(f"error: {e}")
    if len(s["errors"]) > 10:
        lines.append(f"... and {len(s['errors']) - 10} more errors")
    return "\n".join(lines)
