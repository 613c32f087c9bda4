"""Frozen result rows that read as mappings too (``row["speed"]``) and serialise with
:meth:`Record.to_dict`."""

from __future__ import annotations

from dataclasses import asdict, fields

__all__ = ["Record"]


class Record:
    """A frozen result row that also reads as a mapping (``point["speed"]``,
    ``dict(point)``); its JSON form is :meth:`to_dict`."""

    def __getitem__(self, key: str):
        if key in self.keys():
            return getattr(self, key)
        raise KeyError(key)

    def keys(self) -> list[str]:
        """The field names, in declaration order."""
        return [f.name for f in fields(self)]

    def __iter__(self):
        return iter(self.keys())

    def __len__(self) -> int:
        return len(self.keys())

    def get(self, key: str, default=None):
        """The field ``key``, or ``default`` when the row has no such field.

        Parameters
        ----------
        key : str
            A field name.
        default : object, optional
            Returned when ``key`` is not a field. Default None.
        """
        return getattr(self, key) if key in self.keys() else default

    def to_dict(self) -> dict:
        """JSON-serialisable form (plain floats, ints and strings)."""
        return asdict(self)
