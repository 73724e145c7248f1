"""Figures drawn from results (imports results and the bottom layer only)."""
