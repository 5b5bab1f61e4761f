"""Tyre data toolkit: read TTC run files, split them into sweeps, fit MF 6.1, Burckhardt and a
small neural network, write files the plant reads (`python -m co_sim tire ...`)."""


class TireDataError(ValueError):
    """Unusable tyre data or fit: the message names the file, channel or load and what is allowed."""
