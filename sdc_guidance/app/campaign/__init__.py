"""Campaigns: Monte Carlo evaluations and parameter sweeps, inline or on Dask distributed.

A campaign config (YAML, :mod:`.config`) names a scenario (:mod:`.scenarios`), a grid over
its parameters and the laws to compare.  It expands into table solves and Monte Carlo chunks
(:mod:`.tasks`), which :mod:`.engine` runs in this process or on a ``dask.distributed``
cluster, storing every finished chunk in the campaign folder (:mod:`.store`).  The
aggregate (:mod:`.results`, :mod:`.plots`) is computed from the stored chunks in a fixed
order, so it does not depend on how many workers ran them or in which order they finished.

Application layer: the numerics are the package's ``sim/``, ``trigger/`` and ``analysis/``
functions; nothing here imports rclpy.  See docs/campaigns.md.
"""
