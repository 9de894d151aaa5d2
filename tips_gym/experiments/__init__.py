"""Studies that reproduce the paper's comparisons: jobs, backends, tables and figures."""
