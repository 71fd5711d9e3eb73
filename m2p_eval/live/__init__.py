"""Live: play a keyboard, watch the generated pianist move in the browser."""
