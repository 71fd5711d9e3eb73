"""The MIDI2Pose network, weight import, offline and online generation."""
