"""hydraulics_app: the top layer. The main job (``demo``), ``launch``, the ``./hil``
dispatch (``run``, ``bench_dispatch``, ``executables``), the process helpers that start
nodes for tests and benchmarks, the blinded-case generator (``rig_recordings``) and the
benchmarks (``benchmarks/<name>.py`` is ``./hil bench <name>``). Nothing imports it
(.importlinter's layers contract)."""
