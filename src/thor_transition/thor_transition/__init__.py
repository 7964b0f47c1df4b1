"""THOR forward transition: FT-b trajectory optimisation (CasADi), lookup tables and FT sequencer."""
