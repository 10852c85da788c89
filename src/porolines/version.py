"""The package's version: the one place (``porolines.__version__`` and
pyproject.toml's dynamic version read it), a leaf that imports nothing."""

__version__ = "0.3.0"
