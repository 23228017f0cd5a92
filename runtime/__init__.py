"""What every bench process runs on, beside the contract: user errors, signals, pacing, watchdogs, kernel caches, process configuration.

Depends on ``protocol`` alone; ``client_plant``, ``server_controller``, ``dashboard_tui``,
``offline`` and ``hil_bench`` sit on it, and nothing here imports them.
"""
