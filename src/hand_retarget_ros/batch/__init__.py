"""Many replays at once: bags x parameter settings, in-process or as Ray tasks (docs/scale_out.md).

- ``grid``: the settings of a ``--grid KEY=V1,V2,...`` sweep over the retarget parameters (``Setting``).
- ``tasks``: one replay of one bag under one setting (``ReplayTask``), run as ``hand-retarget replay`` runs it;
  its ``TaskResult`` (metrics, or the error that stopped it).
- ``runner``: a list of picklable tasks through one function, serially or on a Ray cluster (local or remote), with
  a tqdm bar and Ray's retries of a task whose worker died (``map_tasks``); ``run_replays`` and ``summary.json``.
- ``cluster``: a Ray head on loopback (``ray start --head --block``), started and stopped by process id, for the
  tests and bench/bench_batch.py.

Ray is imported only where a run asks for it (``--workers N > 1`` or ``--ray ADDRESS``): importing this package, or
``hand_retarget_ros``, does not import it.
"""
