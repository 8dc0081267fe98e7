"""From archived runs to numbers: run sets (stored or fresh, cached), statistics, the paper's claims."""
