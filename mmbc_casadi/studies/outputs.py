"""What a study of ``mmbc reproduce`` returns: its claims, its table and its files."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Claim:
    """One claim and its measured counterpart.

    Attributes
    ----------
    study : str
        The study's name.
    paper : str
        The claim, in the paper's words (or the project's, marked so).
    measured : str
        What was measured, with its numbers.
    holds : bool
        Whether the measurement supports the claim.
    """

    study: str
    paper: str
    measured: str
    holds: bool


@dataclass
class StudyOutput:
    """A study's results: its name, a Markdown table, its claims and the files it wrote."""

    name: str
    table: str
    claims: list[Claim]
    files: list[Path]
