"""Studies that use the engine and the walker: the drop test (drop), passive flight (passive), the
seed's Table 1 (convergence) and the benchmarks against peers measured in the same run (bench).

May import: gaitsim.core, gaitsim.walking, gaitsim.foot, gaitsim.plots and the compiled modules.
"""
