"""Result records and tables: solutions, branches, sweeps, summaries."""
