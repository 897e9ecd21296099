"""Figures (matplotlib, imported only when asked for)."""
