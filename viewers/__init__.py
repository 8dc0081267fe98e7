"""Viewers of sgim-repro (installed as ``sgim_repro.viewers``): pictures of the world, and the Rerun view of
runs (``rerun_sink``: the sink; ``replay``: archives into recordings; ``blueprint``, ``palette``,
``geometry``, ``interest``, ``animation``, ``rows``: its parts; ``serve``: the web viewer; ``screenshots``:
the pictures in docs/viewer.md). See docs/viewer.md.

matplotlib and rerun are imported by the modules that use them, never by the core.
"""
