"""The foot: the foot recording format (recording: reader, writer, validation), the loaders of the
recordings in ../shared/data (datasets), where the COP travels (regions), driven-foot fits and
their validation (fit), and the heel pad from in-vivo heel strikes (heelpad).

May import: gaitsim.core, gaitsim.plots and the compiled modules; never walking or the studies.
"""
