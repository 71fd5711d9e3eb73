"""MIDI to notes and piano roll; beat annotations to per-frame metric features."""
