"""What ``vlrc-eval check`` reports: one ``Finding`` per thing it found."""
from __future__ import annotations

from dataclasses import asdict, dataclass

SEVERITIES = ("error", "warning", "info", "ok")


@dataclass(frozen=True)
class Finding:
    """One thing ``check`` found. severity: error | warning | info | ok. where: the file (and
    line) the finding is about when it is not the dump as a whole."""

    severity: str
    code: str
    message: str
    fix: str | None = None
    sequence: str | None = None
    where: str | None = None

    def text(self) -> str:
        """The message with its file in front (as the table shows it)."""
        return f"{self.where}: {self.message}" if self.where else self.message

    def to_dict(self) -> dict:
        return asdict(self)
