"""Data sets of takes, splits and the virtual pianist."""
