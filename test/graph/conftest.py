"""Fixtures of the graph tests (helpers live in graph_helpers.py)."""

from graph_helpers import graph, ros_env  # noqa: F401
