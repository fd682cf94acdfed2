"""Many simulations: parameter sweeps, Monte Carlo over uncertain loops, the executors and Dask
clusters that run them, and the on-disk chunk store that lets a run resume. Imports the model,
``clegg.analysis`` and ``clegg.simulation``."""
