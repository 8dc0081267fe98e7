"""The canonical record of a run: an MCAP archive of typed JSON events, and its reader."""
