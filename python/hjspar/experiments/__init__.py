"""Experiments that reproduce the SPAR paper's figures and tables (``hjspar-experiment``)."""
