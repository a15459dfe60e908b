"""The paper's metrics as pure numpy functions over learning curves (no torch here).

See :mod:`macph.metrics.curves` for the curve conventions (Eq. 20, Eq. 21, convergence),
:mod:`macph.metrics.stages` for the non-stationary stage metrics (Tables 4-5, recovery time), and
:mod:`macph.metrics.teams` for teams of agents (names before the last ``_``) and their returns.
"""

from macph.metrics.curves import (
    WINDOWS,
    as_curve,
    converged_episode,
    converged_point,
    eval_points,
    final_mean,
    final_window,
    point_end_episode,
    run_average,
    stability_std,
)
from macph.metrics.stages import (
    StageMetrics,
    performance_change_rate,
    recovery_target,
    recovery_time,
    stage_bounds,
    stage_metrics,
)
from macph.metrics.teams import default_agent_names, team_of, team_returns, team_scores, teams

__all__ = [
    "WINDOWS",
    "StageMetrics",
    "as_curve",
    "converged_episode",
    "converged_point",
    "default_agent_names",
    "eval_points",
    "final_mean",
    "final_window",
    "performance_change_rate",
    "point_end_episode",
    "recovery_target",
    "recovery_time",
    "run_average",
    "stability_std",
    "stage_bounds",
    "stage_metrics",
    "team_of",
    "team_returns",
    "team_scores",
    "teams",
]
