"""The paper's own figures that the reproduction is judged against (ActivePusher, ICRA 2026: its
Experiments section and its closed-loop figure), in one place, so that a verdict, its criterion
and the text that names it read the same number. Each says where in the paper it stands; none is
a result of ours."""

from __future__ import annotations

# "active planning ... +9–13 % in average path length" (active against regular sampling), in %
PATH_BAND = (9.0, 13.0)
# planning problems per task (the Experiments' setup), so its "100 %" closed-loop push-to-region
# success is 100 of 100
PROBLEMS = 100
# "residual-BAIT reaches MLP-random's final error with 55 % of the data on average" (learning)
DATA_SHARE = 0.55
# the closed-loop figure: "HACMan can also reach 100 % success but requires orders of magnitude
# more data" — at least one order of magnitude: 10×
HACMAN_RATIO = 10
# the closed-loop figure's HACMan axis: 1,000 … 100,000 environment interactions, one run per task
HACMAN_INTERACTIONS = 100_000


def band_text() -> str:
    """The path-length band as the criteria print it: "[+9, +13] %"."""
    return f"[{PATH_BAND[0]:+g}, {PATH_BAND[1]:+g}] %"
