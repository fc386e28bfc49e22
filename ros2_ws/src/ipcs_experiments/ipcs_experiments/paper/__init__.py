"""One module per experiment, registered by name in ipcs_experiments.registry.

Each module has
- `DESCRIPTION`: the one line `experiments --list` shows;
- `run(out_dir, backend=..., say=..., **options) -> ExperimentResult`, where `out_dir` (Path) is where
  its figures and full-stack recordings go, `backend` is backends.FULL_STACK or backends.IN_PROCESS
  (the default is the one the report uses), and `say` (callable) takes its progress lines;
- optionally `CLI_OPTIONS`: the CLI's options it takes, mapped to `run`'s keywords
  ({"realtime_s": "duration_s"}).

headline.py is the demo's run (`demo`), not registered.
"""
