"""The geocage exception hierarchy.

One root, as rasterio does with ``RasterioError``: callers catch
``GeocageError`` for anything geocage raises on purpose. ``InputError`` means
the user can fix it (a file, a key, a value); the CLI maps it to exit 2.
``InfeasibleError`` means the inputs are fine but no plan exists (too few
vehicles, a cage that cannot close in time); the CLI maps it to exit 1.
"""

from __future__ import annotations

__all__ = ["CRSError", "GeocageError", "InfeasibleError", "InputError"]


class GeocageError(Exception):
    """Root of every error geocage raises on purpose."""


class InputError(GeocageError, ValueError):
    """A bad file, config key or value; the message says how to fix it."""


class CRSError(InputError):
    """A missing, unknown or unsuitable coordinate reference system."""


class InfeasibleError(GeocageError, RuntimeError):
    """The inputs are valid but no plan satisfies them."""
