"""The version of the installed package: the one place ``__version__`` comes from."""
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("clegg")
except PackageNotFoundError:  # pragma: no cover - running from a source tree that was never installed
    __version__ = "0.0.0"
