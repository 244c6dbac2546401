"""Walking: the Fourier joint trajectories (trajectories: the fit to Winter's angles and the gaits
searched from it, the default one human-like), the walker with its
controllers in C (walker), the cost of a walk (cost), the search that tuned the defaults (tune) and
the `gaitsim walk` job with its files and figures (job).

May import: gaitsim.core, gaitsim.plots and the compiled modules; never the foot or the studies.
"""
