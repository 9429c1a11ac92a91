"""Spectral-clustering judge, transition trials, Table 1 and reports."""
