"""Excerpts, audio, drawing, encoding and the manifest of a study's clips."""
