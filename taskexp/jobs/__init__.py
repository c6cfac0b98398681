"""Jobs: run-or-reuse against the results database, and executors for sweeps."""
