"""The exceptions tssr raises besides Python's own (``OSError`` and its subclasses for files,
``TypeError`` for arguments of the wrong kind). The native module raises them too."""

from __future__ import annotations

__all__ = ["Error", "InvalidInputError", "CheckpointError", "DeviceError", "GenerationError"]


class Error(Exception):
    """Base class of tssr's own exceptions."""


class InvalidInputError(Error, ValueError):
    """An input tssr cannot use: an array of the wrong shape or dtype, a NaN coordinate, a face
    count out of range, an unreadable mesh file's content, an unknown option value. A ``ValueError``.
    """


class CheckpointError(Error):
    """A checkpoint that cannot be loaded: not a tssr checkpoint, damaged, or not matching its config."""


class DeviceError(Error):
    """The device asked for is not available (e.g. ``cuda`` in a build without CUDA)."""


class GenerationError(Error):
    """The model ran but gave no usable mesh (e.g. every generated face collapsed when decoded)."""


# Shown (and pickled) as what users import: tssr.InvalidInputError, not tssr._errors.InvalidInputError.
for _cls in (Error, InvalidInputError, CheckpointError, DeviceError, GenerationError):
    _cls.__module__ = "tssr"
