"""Viewers of sgim-repro (installed as ``sgim_repro.viewers``): pictures of the world and, later, Rerun views.

matplotlib is imported lazily by each module, never by the core.
"""
