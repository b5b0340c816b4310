"""Run orchestration without ROS: the run folder and its locks, the namespace claim, the run key, best-policy files,
what a run evaluates, the lease scheduler, and child processes stopped by PID. The runner, the evolver node and
bringup are built on it."""
