"""ABS co-simulation master: runs fmus/AbsSystem.ssp (plant + ABS controller) from TOML scenarios."""

__all__ = ["__version__"]
__version__ = "0.1.0"
