"""The survey web application."""
