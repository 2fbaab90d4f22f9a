"""
The whole node graph as OS processes: plan, supervise, collect, lockstep and recorded runs.

``plan`` (parameters, expected connections) <- ``processes`` (start, watch, stop) and
``collector`` (the in-process observer) <- ``run`` (:func:`run_graph`).
"""

from fsmc_ros.graph.plan import GraphError, NODES
from fsmc_ros.graph.run import GraphResult, run_graph

__all__ = ['GraphError', 'GraphResult', 'NODES', 'run_graph']
