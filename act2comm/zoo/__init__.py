"""The committed results: the capacity study, the checkpoint zoo's rows and their
re-runs, sweeps, and the tables and figures drawn from them."""
