"""``clegg run STUDY.toml``: the study-file schema, building loops from it, running the sweep or
Monte Carlo it asks for, and plotting and saving what it produced (``study_file`` is the entry)."""
