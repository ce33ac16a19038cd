"""Architecture sweeps of PPO agents: compose a Hydra config, expand it to
jobs, dispatch them to workers and record everything in one SQLite ledger.

``python -m sweep +experiment=NAME [key=value ...]``; see sweep/__main__.py.
"""
