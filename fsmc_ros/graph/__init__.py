"""
The whole node graph as OS processes: plan, supervise, collect, lockstep and recorded runs.

``plan`` (parameters, expected connections) <- ``processes`` (start, watch, stop) and
``collector`` (the in-process observer) <- ``run`` (:func:`run_graph`).
"""

from importlib import import_module
from typing import Any

from fsmc_ros.graph.plan import GraphError, NODES

__all__ = ['GraphError', 'GraphResult', 'NODES', 'run_graph']


def __getattr__(name: str) -> Any:
    """Return ``run_graph`` or ``GraphResult``, importing ``run`` on first use (PEP 562)."""
    if name in ('GraphResult', 'run_graph'):
        value = getattr(import_module('fsmc_ros.graph.run'), name)
        globals()[name] = value
        return value
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
