"""File readers and writers; everything converts to the canonical Sequence here."""

from posefix.io.expmap import read_expmap
from posefix.io.npz import atomic_savez, load, save
from posefix.io.resample import resample

__all__ = ["atomic_savez", "load", "read_expmap", "resample", "save"]
