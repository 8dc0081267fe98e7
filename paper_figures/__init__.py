"""The paper's figures, one module per figure (installed as ``sgim_repro.paper_figures``).

Not written yet: it arrives with the figures issue; nothing here is importable API so far.
"""
