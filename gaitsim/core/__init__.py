"""The engine: compiled models with named layouts (model), their parameters, the contact laws and
the contact-augmented system (contact), integration behind one API (simulate), static equilibria
(statics), MJCF export (mjcf), the TOML readers (tomlfiles) and the recordings folder (datafolder).

May import: the compiled modules (gaitsim._kernels, gaitsim._sim, gaitsim._<model>) and itself.
It knows nothing of walking, feet, studies or figures.
"""
