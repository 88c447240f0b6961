"""Adapters that let other toolkits run saltorch's trackers (each an optional extra of the package)."""

__all__: list[str] = []
