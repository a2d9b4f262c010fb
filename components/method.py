"""A learning method: a model kind (`components.learning.models.MODEL_KINDS`) trained on pushes an
acquisition strategy (`components.learning.acquisition.STRATEGIES`) chose, written MODEL-STRATEGY
(`residual-bait`, `mlp-random`).

That written form is a name the user types (a sweep's `planning.models`), a part of cell keys
(`learn/mug/residual-bait/seed0`) and folder names, and a column of the reports; it is built by
`str(Method(...))` and split by `Method.parse` here, and nowhere else, so the separator and the
check of its shape live once.
"""

from __future__ import annotations

from dataclasses import dataclass

SEPARATOR = "-"


@dataclass(frozen=True, order=True)
class Method:
    """A model kind with an acquisition strategy; `str()` gives MODEL-STRATEGY."""

    model: str
    strategy: str

    def __post_init__(self) -> None:
        for part in (self.model, self.strategy):
            if not part or SEPARATOR in part:
                raise ValueError(f"a method's model and strategy are names without {SEPARATOR!r}: "
                                 f"got model {self.model!r}, strategy {self.strategy!r}")

    def __str__(self) -> str:
        return f"{self.model}{SEPARATOR}{self.strategy}"

    @classmethod
    def parse(cls, text: str) -> Method:
        """`residual-bait` → Method("residual", "bait"); ValueError naming the expected shape."""
        parts = str(text).split(SEPARATOR)
        if len(parts) != 2 or not all(parts):
            raise ValueError(f"method {text!r} must look like MODEL{SEPARATOR}STRATEGY, e.g. residual-bait")
        return cls(parts[0], parts[1])
