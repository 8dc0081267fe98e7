"""The ``sgim-repro`` command line (installed as ``sgim_repro.cli``): parse, build a config, call the library."""
