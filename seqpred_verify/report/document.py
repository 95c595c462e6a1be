"""The report as data: what :mod:`.build` collects and :mod:`.render` renders."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["Report", "ReportFigure"]


@dataclass(frozen=True)
class ReportFigure:
    """One figure: its file name, title, caption and PNG bytes."""

    id: str
    file: str
    title: str
    caption: str
    paper_figure: int | None
    png: bytes = field(repr=False)


@dataclass(frozen=True, eq=False)
class Report:
    """A collected report: the canonical data (what ``data.json`` holds) and the figures.

    Attributes
    ----------
    name : str
    data : dict
        JSON-ready, rounded (:func:`canonical`); validated against ``schema.json``.
    figures : tuple of ReportFigure
    """

    name: str
    data: dict[str, Any]
    figures: tuple[ReportFigure, ...]

    @property
    def ok(self) -> bool:
        """True when the paper's initial data show GAS evidence (the simulation converged)."""
        return self.data["simulation"]["status"] == "converged"
