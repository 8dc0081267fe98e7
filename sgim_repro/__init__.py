"""sgim-repro: a logging-first reproduction of SGIM-ACTS (Nguyen & Oudeyer, Paladyn 2012)."""

__version__ = "0.1.0"
