"""m2p-eval: perception studies of generated pianist motion (MIDI2Pose, Li and Maezawa 2018)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("m2p-eval")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+source"

__all__ = ["__version__"]
