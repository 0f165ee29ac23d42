"""Placeholder: implemented in the ES-variants issue."""
