"""Published datasets of archived runs (installed as ``sgim_repro.datasets``).

Not written yet: it arrives with the datasets issue; nothing here is importable API so far.
"""
