"""The RQ3 results Dennler et al. report, as printed (appendix table "User study subjective
metrics and rankings", the main text, and the table of scale items).

14 participants, two blocks (physical, social) of three trials each; BA and EOU
are four-item scales on 0-8 (main text); the block rank uses 0 = lowest.
Where the main text and the appendix table differ (p for BA: .033 / .009 in
the text, .032 / .006 in the table; for EOU .016 vs .011; for the rank .022 /
.009 vs .016 / .004) the table is used, since it lists every pair.
"""

from __future__ import annotations

N_PARTICIPANTS = 14
N_BLOCKS = 2
N_ITEMS = 4

# measure -> algorithm -> mean (Table "Means of self-reported results")
MEANS: dict[str, dict[str, float]] = {
    "BA": {"cmaes-ig": 5.18, "cmaes": 4.69, "infogain": 4.48},
    "EOU": {"cmaes-ig": 5.50, "cmaes": 4.87, "infogain": 5.13},
    "block_rank": {"cmaes-ig": 1.48, "cmaes": 0.89, "infogain": 0.63},
}

# measure -> (alg 1, alg 2, W, p, Hedges' g), the appendix table's rows
COMPARISONS: dict[str, list[tuple[str, str, float, float, float]]] = {
    "BA": [
        ("cmaes-ig", "cmaes", 15.0, 0.032, 0.38),
        ("cmaes-ig", "infogain", 5.5, 0.006, 0.41),
        ("cmaes", "infogain", 41.5, 0.797, 0.04),
    ],
    "EOU": [
        ("cmaes-ig", "cmaes", 5.5, 0.011, 0.56),
        ("cmaes-ig", "infogain", 23.0, 0.223, 0.29),
        ("cmaes", "infogain", 28.5, 0.434, -0.29),
    ],
    "block_rank": [
        ("cmaes-ig", "cmaes", 3.0, 0.016, 1.26),
        ("cmaes-ig", "infogain", 0.0, 0.004, 1.75),
        ("cmaes", "infogain", 15.5, 0.438, 0.42),
    ],
}

# Cronbach's alpha per scale (main text and the items table)
ALPHA: dict[str, float] = {"BA": 0.97, "EOU": 0.89}
