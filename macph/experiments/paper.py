"""The paper's own numbers, as data (Wang et al., Mathematics 13, 1738: MACPH).

Every number is copied from the paper's text: Tables 2-5 and the values quoted in Sections 5.1.1
(Figure 4) and 5.1.2 (Figure 5). Figures 4-5 themselves are images; only the quoted cells are known.
Rewards are the team episode return on the paper's scale (higher is better). Converged episodes are
absolute episode numbers; ``None`` where the paper prints "-" (stage 1 of Tables 4-5).

Also here: the paper's protocol constants that the report needs (window sizes, paper defaults of the
swept hyperparameters).
"""

from __future__ import annotations

from dataclasses import dataclass

from macph.envs.schedule import PAPER_CHANGE_POINTS

__all__ = [
    "PaperRow",
    "PaperStage",
    "PaperStageRow",
    "PaperTable",
    "PaperStageTable",
    "HeatmapQuote",
    "TABLE2",
    "TABLE3",
    "TABLE4",
    "TABLE5",
    "STANDARD_TABLES",
    "NONSTATIONARY_TABLES",
    "FIGURE4_NORMALISED",
    "FIGURE5_QUOTES",
    "WINDOWS",
    "SENSITIVITY_WINDOW",
    "DEFAULT_RECENT",
    "DEFAULT_SIGMA0",
    "DEFAULT_SIGMA_DES",
    "base_scenario",
    "paper_name",
    "standard_table",
    "nonstationary_table",
]


@dataclass(frozen=True)
class PaperRow:
    """One row of Table 2/3."""

    algorithm: str
    mean: float
    """Average reward r̄ over the final window (Eq. 20)."""
    std: float
    """Standard deviation σ̄ (Eq. 21)."""
    converged_episode: int


@dataclass(frozen=True)
class PaperTable:
    """Table 2 or 3: a standard scenario, one row per algorithm."""

    name: str
    scenario: str
    episodes: int
    window: int
    rows: tuple[PaperRow, ...]

    def row(self, algorithm: str) -> PaperRow | None:
        return next((r for r in self.rows if r.algorithm == paper_name(algorithm)), None)


@dataclass(frozen=True)
class PaperStage:
    """One stage of one algorithm in Table 4/5."""

    change_point: int
    """Episode at which the stage starts (0 for stage 1)."""
    mean: float
    std: float
    converged_episode: int | None


@dataclass(frozen=True)
class PaperStageRow:
    """One algorithm of Table 4/5: its three stages and the performance change rate (percent)."""

    algorithm: str
    stages: tuple[PaperStage, ...]
    perf_change_rate: float


@dataclass(frozen=True)
class PaperStageTable:
    """Table 4 or 5: a non-stationary scenario."""

    name: str
    scenario: str
    episodes: int
    change_points: tuple[int, ...]
    window: int
    rows: tuple[PaperStageRow, ...]

    def row(self, algorithm: str) -> PaperStageRow | None:
        return next((r for r in self.rows if r.algorithm == paper_name(algorithm)), None)


@dataclass(frozen=True)
class HeatmapQuote:
    """A Figure 5 cell quoted in the text."""

    value: float
    sigma0: float
    sigma_des: float


def paper_name(preset: str) -> str:
    """The paper's spelling of a preset name (``"macph"`` -> ``"MACPH"``)."""
    return preset.strip().upper()


def base_scenario(scenario: str) -> str:
    """``"navigation-ns"`` -> ``"navigation"``: the scenario family (for window sizes and tables)."""
    return scenario.split("-")[0]


TABLE2 = PaperTable(
    name="Table 2",
    scenario="navigation",
    episodes=60_000,
    window=40,
    rows=(
        PaperRow("MADDPG", -64.77, 3.04, 50_500),
        PaperRow("MAC", -57.81, 3.01, 49_500),
        PaperRow("MAP", -58.96, 2.96, 48_500),
        PaperRow("MAH", -53.24, 2.93, 50_000),
        PaperRow("MACPH", -44.43, 2.86, 50_000),
    ),
)

TABLE3 = PaperTable(
    name="Table 3",
    scenario="communication",
    episodes=30_000,
    window=20,
    rows=(
        PaperRow("MADDPG", -22.83, 0.59, 27_000),
        PaperRow("MAC", -19.05, 0.50, 27_500),
        PaperRow("MAP", -20.50, 0.50, 26_500),
        PaperRow("MAH", -18.01, 0.49, 26_000),
        PaperRow("MACPH", -15.93, 0.37, 24_000),
    ),
)


def _ns(
    algorithm: str, cps: tuple[int, int], stages: tuple[tuple[float, float, int | None], ...], rate: float
) -> PaperStageRow:
    starts = (0, *cps)
    return PaperStageRow(
        algorithm,
        tuple(PaperStage(c, m, s, e) for c, (m, s, e) in zip(starts, stages)),
        rate,
    )


_NAV_CP = PAPER_CHANGE_POINTS["navigation-ns"]
TABLE4 = PaperStageTable(
    name="Table 4",
    scenario="navigation-ns",
    episodes=80_000,
    change_points=_NAV_CP,
    window=40,
    rows=(
        _ns("DDPG", _NAV_CP, ((-116.04, 1.67, None), (-118.79, 1.46, 57_200), (-107.74, 1.50, 66_500)), 7.15),
        _ns("MADDPG", _NAV_CP, ((-73.68, 0.93, None), (-71.85, 1.41, 57_700), (-58.40, 0.92, 75_700)), 20.74),
        _ns("MATD3", _NAV_CP, ((-65.17, 1.16, None), (-63.78, 1.60, 58_300), (-46.20, 1.17, 77_100)), 29.11),
        _ns("MACPH", _NAV_CP, ((-47.45, 1.04, None), (-53.06, 0.69, 56_700), (-41.86, 0.88, 60_500)), 11.78),
    ),
)

_COM_CP = PAPER_CHANGE_POINTS["communication-ns"]
TABLE5 = PaperStageTable(
    name="Table 5",
    scenario="communication-ns",
    episodes=40_000,
    change_points=_COM_CP,
    window=20,
    rows=(
        _ns("DDPG", _COM_CP, ((-34.52, 0.85, None), (-37.58, 1.02, 26_800), (-33.95, 0.89, 33_800)), 1.65),
        _ns("MADDPG", _COM_CP, ((-24.65, 0.70, None), (-24.57, 0.72, 27_600), (-21.78, 0.64, 32_900)), 11.64),
        _ns("MATD3", _COM_CP, ((-21.96, 0.58, None), (-21.14, 0.67, 29_400), (-18.06, 0.49, 36_500)), 17.76),
        _ns("MACPH", _COM_CP, ((-15.55, 0.53, None), (-17.77, 0.73, 24_600), (-14.44, 0.48, 32_800)), 7.14),
    ),
)

STANDARD_TABLES: dict[str, PaperTable] = {t.scenario: t for t in (TABLE2, TABLE3)}
NONSTATIONARY_TABLES: dict[str, PaperStageTable] = {t.scenario: t for t in (TABLE4, TABLE5)}

# Section 5.1.1: normalised final reward per transition-buffer size |T| (only the quoted bars).
FIGURE4_NORMALISED: dict[str, dict[int, float]] = {
    "navigation": {32: 0.00, 64: 0.58, 128: 1.00, 256: 0.65},
    "communication": {32: 0.00, 64: 0.42, 128: 1.00, 256: 0.44},
}

# Section 5.1.2: best and worst Figure 5 cells (M = 10).
FIGURE5_QUOTES: dict[str, dict[str, HeatmapQuote]] = {
    "navigation": {
        "best": HeatmapQuote(-56.40, 0.2, 0.1),
        "worst": HeatmapQuote(-82.88, 0.3, 0.05),
    },
    "communication": {
        "best": HeatmapQuote(-20.38, 0.2, 0.1),
        "worst": HeatmapQuote(-23.29, 0.3, 0.2),
    },
}

from macph.metrics import WINDOWS  # noqa: E402 - one definition, in the metrics layer

WINDOWS = WINDOWS
"""Window size M of Tables 2-5 by scenario family (Sections 5.2 and 5.3)."""
SENSITIVITY_WINDOW = 10
"""Window size M of the sensitivity studies, Figures 4-5 (Section 5.1)."""
DEFAULT_RECENT = 128
"""Transition-buffer size |T| chosen in Section 5.1.1 (Table 1)."""
DEFAULT_SIGMA0 = 0.2
DEFAULT_SIGMA_DES = 0.1
"""APSN σ_0 and σ_des chosen in Section 5.1.2."""


def standard_table(scenario: str) -> PaperTable | None:
    """Table 2/3 for a standard scenario name, None for an unknown one."""
    return STANDARD_TABLES.get(scenario)


def nonstationary_table(scenario: str) -> PaperStageTable | None:
    """Table 4/5 for ``navigation-ns`` / ``communication-ns``, None for any other name."""
    return NONSTATIONARY_TABLES.get(scenario)
