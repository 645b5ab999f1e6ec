"""Behaviour-tree layer of staxbt: BehaviorTree.CPP v4 XML trees run on py_trees.

Task logic lives in XML files under ``trees/`` (the format Groot2 edits). This package turns
them into py_trees behaviours with BehaviorTree.CPP's semantics:

* :mod:`staxbt.bt.ports` — how a node declares its ports once, and reaches the blackboard
  only through them (:class:`~staxbt.bt.ports.PortBehaviour`).
* :mod:`staxbt.bt.controls` — Sequence, Fallback, their reactive forms, Parallel, RecoveryNode.
* :mod:`staxbt.bt.decorators` — Inverter, RetryUntilSuccessful, Repeat, Timeout, Delay, ….
* :mod:`staxbt.bt.registry` — the node registry, the built-in leaves, the Groot2 model and
  the Markdown node table, all derived from the port declarations.
* :mod:`staxbt.bt.loader` — XML to behaviours, with every problem reported before the first
  tick as ``FILE:LINE: what is wrong — what to do``.
* :mod:`staxbt.bt.cli` — the ``check`` / ``model`` commands as functions returning exit codes.
"""
