"""The test suite (not installed): tests, fixtures in ``conftest.py``, plain helper modules."""
