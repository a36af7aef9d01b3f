"""Reports of every command: the HTML report, the optimisation report, PNG plots."""
