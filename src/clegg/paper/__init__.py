"""``clegg paper``: the paper's studies (claims 1-7), one module per claim group, their figures
and the HTML report; ``clegg.paper.run.run_paper`` runs them all."""
