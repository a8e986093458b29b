"""``report.md`` and ``report.html`` from one document, so the two never disagree.

The document is a list of blocks (headings, paragraphs, tables, figures). The
HTML is self-contained: styles inline, figures inlined as SVG, no script and
no network access.
"""

from __future__ import annotations

import html
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from preflab.analysis.analyze import POOLED, RANK
from preflab.analysis.figures import label

Block = tuple[str, Any]  # ("h1" | "h2" | "p" | "table" | "figure", content)


@dataclass(frozen=True)
class Table:
    header: list[str]
    rows: list[list[str]]


def num(value: float | None, digits: int = 2) -> str:
    if value is None:
        return "–"
    return f"{value:.{digits}f}"


def pval(p: float | None) -> str:
    if p is None:
        return "–"
    return "< .001" if p < 0.001 else f"{p:.3f}".replace("0.", ".", 1)


def _unit(unit: str) -> str:
    return "pooled" if unit == POOLED else unit


def _measure(measure: str) -> str:
    return "block rank" if measure == RANK else measure


def document(analysis: dict[str, Any], figures: dict[str, Path]) -> list[Block]:
    s = analysis["settings"]
    n = analysis["n"]
    study = analysis["study"]
    out: list[Block] = [
        ("h1", f"Analysis of study {study['id']}: {study['name']}"),
        (
            "p",
            f"Protocol `{study['protocol_name']}`, exported {study['exported_at']}, analysed "
            f"{analysis['generated_at']} by PrefLab {analysis['preflab_version']} "
            f"(analysis schema {analysis['schema_version']}).",
        ),
    ]
    out += [("p", f"**Note.** {note}") for note in analysis["notes"]]

    out.append(("h2", "Participants"))
    out.append(
        (
            "p",
            f"{n['enrolled']} enrolled, {n['consented']} consented ({n['declined']} declined), "
            f"{n['completed']} completed, {n['in_progress']} in progress; "
            f"**{n['analysed']} analysed**, {len(n['excluded'])} excluded.",
        )
    )
    if "flow" in figures:
        out.append(("figure", ("flow", "Participant flow")))
    if n["excluded"]:
        out.append(
            (
                "table",
                Table(
                    ["participant", "label", "why excluded"],
                    [
                        [str(e["participant_id"]), e["label"], "; ".join(e["reasons"])]
                        for e in n["excluded"]
                    ],
                ),
            )
        )

    if analysis["scales"]:
        out.append(("h2", "Scales"))
        rows = []
        for name, sc in analysis["scales"].items():
            units = [(POOLED, sc), *sc["per_block"].items()]
            for unit, v in units:
                ci = v["alpha_ci"]
                rows.append(
                    [
                        name,
                        _unit(unit),
                        ", ".join(
                            f"{i} (reversed)" if i in sc["reverse_keyed"] else i
                            for i in sc["items"]
                        ),
                        str(v["n_responses"]),
                        num(v["cronbach_alpha"]),
                        f"[{num(ci[0])}, {num(ci[1])}]" if ci else "–",
                    ]
                )
        out.append(
            (
                "table",
                Table(
                    [
                        "scale",
                        "block",
                        "items",
                        "responses",
                        "Cronbach's α",
                        f"{int(s['confidence'] * 100)} % CI (Feldt)",
                    ],
                    rows,
                ),
            )
        )
        if "scales" in figures:
            out.append(("figure", ("scales", "Scale scores by algorithm")))

    if analysis["descriptives"]:
        out.append(("h2", "Means by algorithm"))
        out.append(
            (
                "table",
                Table(
                    ["measure", "block", "algorithm", "n", "mean", "SD", "SE", "median"],
                    [
                        [
                            _measure(d["measure"]),
                            _unit(d["block"]),
                            label(d["algorithm"]),
                            str(d["n"]),
                            num(d["mean"]),
                            num(d["sd"]),
                            num(d["se"]),
                            num(d["median"]),
                        ]
                        for d in analysis["descriptives"]
                    ],
                ),
            )
        )

    omnibus = analysis["omnibus"] + (analysis["block_rank"] or {}).get("omnibus", [])
    comparisons = analysis["comparisons"] + (analysis["block_rank"] or {}).get("comparisons", [])
    if omnibus:
        out.append(("h2", "Across algorithms (Friedman)"))
        out.append(
            (
                "table",
                Table(
                    ["measure", "block", "n", "χ²", "df", "p", "Kendall's W"],
                    [
                        [
                            _measure(o["measure"]),
                            _unit(o["block"]),
                            str(o["n"]),
                            num(o["chi2"]),
                            str(o["df"]),
                            pval(o["p"]),
                            num(o["kendall_w"]),
                        ]
                        for o in omnibus
                    ],
                ),
            )
        )
    if comparisons:
        corr = s["correction"]
        out.append(("h2", "Pairwise comparisons (Wilcoxon signed-rank)"))
        out.append(
            (
                "table",
                Table(
                    [
                        "measure",
                        "block",
                        "Alg. 1",
                        "Alg. 2",
                        "n",
                        "zeros",
                        "mean 1",
                        "mean 2",
                        "W",
                        "p",
                        f"p ({corr})",
                        "Hedges' g",
                        "d_z",
                    ],
                    [
                        [
                            _measure(c["measure"]),
                            _unit(c["block"]),
                            label(c["a"]),
                            label(c["b"]),
                            str(c["n"]),
                            str(c["n_zero"]),
                            num(c["mean_a"]),
                            num(c["mean_b"]),
                            num(c["W"], 1),
                            pval(c["p"]) + (" †" if c["p_method"] == "normal" else ""),
                            pval(c["p_adjusted"]) + (" *" if c["significant"] else ""),
                            num(c["hedges_g"]),
                            num(c["cohens_dz"]),
                        ]
                        for c in comparisons
                    ],
                ),
            )
        )
        out.append(
            (
                "p",
                f"\\* significant at α = {s['alpha']} after the {corr} correction (one family "
                "per measure and block). † normal approximation (more than "
                f"{s['wilcoxon_exact_max_n']} non-zero differences); otherwise exact.",
            )
        )
    if analysis["block_rank"] and "block_rank" in figures:
        out.append(("figure", ("block_rank", "End-of-block ranks by algorithm")))
    if "curves" in figures:
        out.append(("h2", "Learning curves"))
        curves = analysis["curves"]
        text = (
            "Per algorithm, mean ± SE over trials. Each trial is measured against its own final "
            "estimate w_T (a person's true preference is unknown)."
        )
        if curves["n_with_hidden_reward"]:
            text += (
                f" For the {curves['n_with_hidden_reward']} simulated participants of "
                "`preflab pilot` the hidden reward ω* is known and shown as well."
            )
        out += [("p", text), ("figure", ("curves", "Learning curves"))]

    out.append(("h2", "Methods"))
    zero = {
        "wilcox": "zero differences are dropped before ranking (Wilcoxon's method)",
        "pratt": "zero differences are ranked with the others, then dropped (Pratt's method)",
    }[s["zero_method"]]
    out += [
        (
            "p",
            "Scale score of a trial: the mean of its items, reverse-keyed items scored as "
            "min + max − answer. Pooled values: each participant's mean over the blocks in "
            "which they met the algorithm. Cronbach's α over all analysed trial questionnaires "
            "(one row per trial; repeated trials of one person make Feldt's interval optimistic).",
        ),
        (
            "p",
            f"Wilcoxon signed-rank test, two-sided: {zero}; tied |differences| get midranks; "
            "W = min(W+, W−); exact p from the distribution of W+ over all sign patterns given "
            f"the observed midranks, for up to {s['wilcoxon_exact_max_n']} non-zero differences, "
            "else the tie-corrected normal approximation.",
        ),
        (
            "p",
            "Hedges' g for paired data: g = J · (mean₁ − mean₂) / √((SD₁² + SD₂²) / 2) with "
            "J = 1 − 3 / (8n − 9) (Cohen's d_av with Hedges' correction at df = 2(n − 1)). "
            "d_z = mean of the differences / their SD. Friedman's χ² is tie-corrected; "
            "Kendall's W = χ² / (n (k − 1)).",
        ),
        (
            "p",
            f"Multiple comparisons: {s['correction']} over the pairs of one measure in one block "
            "(or pooled). Participants included: "
            + ("simulated ones too; " if s["include_simulated"] else "real participants only; ")
            + (
                "incomplete ones with the data they have."
                if s["include_incomplete"]
                else "only those who completed the study."
            )
            + (
                f" Excluding data-quality flags: {', '.join(s['exclude_flags'])}."
                if s["exclude_flags"]
                else ""
            ),
        ),
    ]
    return out


# ------------------------------------------------------------------ rendering


def markdown(doc: list[Block], figures: dict[str, Path], base: Path) -> str:
    lines: list[str] = []
    for kind, content in doc:
        if kind == "h1":
            lines += [f"# {content}", ""]
        elif kind == "h2":
            lines += [f"## {content}", ""]
        elif kind == "p":
            lines += [content, ""]
        elif kind == "table":
            lines.append("| " + " | ".join(content.header) + " |")
            lines.append("|" + "---|" * len(content.header))
            lines += [
                "| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in content.rows
            ]
            lines.append("")
        elif kind == "figure":
            name, caption = content
            lines += [f"![{caption}]({figures[name].relative_to(base).as_posix()})", ""]
    return "\n".join(lines)


_STYLE = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;max-width:1100px;margin:2em auto;
padding:0 1em;color:#1d2330;line-height:1.45}
h1{font-size:1.5em}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid #dde3ea}
table{border-collapse:collapse;margin:.6em 0;font-size:.88em}
th,td{border:1px solid #dde3ea;padding:.25em .55em;text-align:left}th{background:#f2f5f9}
td{font-variant-numeric:tabular-nums}figure{margin:1em 0}svg{max-width:100%;height:auto}
code{background:#f2f5f9;padding:0 .2em}
"""


def _inline(text: str) -> str:
    escaped = html.escape(text)
    escaped = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", escaped)
    escaped = re.sub(r"`(.+?)`", r"<code>\1</code>", escaped)
    return escaped.replace("\\*", "*")


def _svg(path: Path) -> str:
    text = path.with_suffix(".svg").read_text(encoding="utf-8")
    start = text.find("<svg")
    return text[start:] if start >= 0 else text


def html_report(doc: list[Block], figures: dict[str, Path]) -> str:
    title = next((c for k, c in doc if k == "h1"), "Analysis")
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>",
    ]
    for kind, content in doc:
        if kind in ("h1", "h2"):
            parts.append(f"<{kind}>{_inline(content)}</{kind}>")
        elif kind == "p":
            parts.append(f"<p>{_inline(content)}</p>")
        elif kind == "table":
            head = "".join(f"<th>{html.escape(h)}</th>" for h in content.header)
            body = "".join(
                "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>"
                for row in content.rows
            )
            parts.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        elif kind == "figure":
            name, caption = content
            parts.append(
                f"<figure>{_svg(figures[name])}<figcaption>{html.escape(caption)}</figcaption></figure>"
            )
    parts.append("</body></html>")
    return "\n".join(parts)
