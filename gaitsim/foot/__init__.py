"""The foot: the foot recording format (recording: reader, writer, validation), the loaders of the
recordings in ../shared/data (datasets), where the COP travels (regions), driven-foot fits with
prescribed kinematics and their validation (fit), the fit with the kinematics estimated with the
physics (eiv) and the lab's measurement chain it models (chain), synthetic stances of known truth
for its recovery test (synth), and the heel pad from in-vivo heel strikes (heelpad).

May import: gaitsim.core, gaitsim.plots and the compiled modules; never walking or the studies.
"""
