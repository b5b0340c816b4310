"""The benchmarks behind docs/performance.md. Not installed with amfea_ros: run them from the repository root as
``python -m benchmarks.<name>`` (``python -m benchmarks.<name> --help`` for each one's usage)."""
