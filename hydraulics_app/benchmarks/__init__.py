"""The benchmarks: ``benchmarks/<name>.py`` is ``./hil bench <name>`` (bench_dispatch)."""
