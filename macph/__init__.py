"""macph: cooperative multi-agent RL in non-stationary environments with unknown change points.

Axis order everywhere: ``[run, (env,) agent, ...features]``. Runs are a batch axis: one process
trains R independent runs in lockstep.
"""

__version__ = "0.1.0"
