"""The test suite; its shared helpers are :mod:`tests.helpers`."""
