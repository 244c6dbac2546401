"""The gait search for least metabolic cost (`gaitsim optimize`, `gaitsim compare-search`): a named
search space over the joint trajectories' Fourier coefficients (and, when asked, controller
settings), the cost of transport of a ten-step walk held to its purpose, the seed's two pattern
searches and CMA-ES behind one ask/tell interface, serial, process and Dask executors, and a run
that logs every evaluation and checkpoints every iteration."""
