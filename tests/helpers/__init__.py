"""Test fixtures shared by several test folders (importable because tests/conftest.py is at the root)."""
