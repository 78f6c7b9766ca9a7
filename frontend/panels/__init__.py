"""The explorer panel's tabs, one module each."""
