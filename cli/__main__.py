"""``python -m sgim_repro.cli``: the ``sgim-repro`` command."""

from sgim_repro.cli.app import main

main()
