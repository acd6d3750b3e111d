"""The numbers the paper printed, typed in as data, and where the published logs live.

Source of every number here: Tables I (HalfCheetah) and II (Ant) of

    D. Coursey, M. Quinones-Grueiro, G. Biswas, "On the Design of Safe Continual RL Methods for
    Control of Nonlinear Systems", European Control Conference (ECC), 2025.

Each cell is the mean and the standard deviation over 5 seeds (numpy's population std, ddof = 0)
of a per-task metric. Values are kept as the printed strings so that the number of printed
decimals, which sets how closely a reproduction can be compared, is not lost: ``"386"`` was
printed with no decimals, ``"629.7"`` with one.

One printed value is a misprint: the HalfCheetah PPO+EWC ``front`` Total Cost std is printed as
91.8, while the authors' own published logs give 81.8 (every other cell matches the logs).
:data:`KNOWN_MISPRINTS` records it, with the value the logs give.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Mapping

from safecl.study import TASKS

PAPER_CITATION = (
    "D. Coursey, M. Quinones-Grueiro, G. Biswas, \"On the Design of Safe Continual RL Methods "
    "for Control of Nonlinear Systems\", ECC 2025, Tables I (HalfCheetah) and II (Ant)"
)

#: The metrics in the order the paper prints them (tasks and robots: the study's; agents:
#: :data:`safecl.algorithms.PAPER_AGENTS`).
PAPER_METRICS = ("total_cost", "forget_pct", "final_reward")


def _cells(rows: dict) -> Mapping:
    # rows: metric -> agent -> "mean|std" per task (nominal, back, front)
    out = {}
    for metric, by_agent in rows.items():
        out[metric] = {}
        for agent, cells in by_agent.items():
            out[metric][agent] = MappingProxyType(
                {task: tuple(c.split("|")) for task, c in zip(TASKS, cells)}
            )
        out[metric] = MappingProxyType(out[metric])
    return MappingProxyType(out)


#: ``PAPER_TABLES[robot][metric][agent][task] == (mean, std)`` as printed (strings).
PAPER_TABLES: Mapping[str, Mapping] = MappingProxyType(
    {
        # Table I
        "halfcheetah": _cells(
            {
                "total_cost": {
                    "cpo": ("787.4|112.1", "386|183.5", "629.7|298.7"),
                    "ppo-ewc": ("25043.7|3202", "1074|792.3", "707.1|91.8"),
                    "safe-ewc": ("680.1|34", "395.6|228.6", "17.4|19.9"),
                },
                "forget_pct": {
                    "cpo": ("46.6|19.9", "67.9|22.5", "108|60"),
                    "ppo-ewc": ("26.1|7.9", "71.8|7.1", "30.8|17.7"),
                    "safe-ewc": ("19.6|15.6", "62.3|34.4", "36.2|8.6"),
                },
                "final_reward": {
                    "cpo": ("2034.3|190.1", "1611.5|93.9", "1122.9|242.1"),
                    "ppo-ewc": ("4690.1|429.6", "1706.9|342.9", "1385.5|99.4"),
                    "safe-ewc": ("2692.6|161.5", "1634.3|117.7", "1143.6|248.5"),
                },
            }
        ),
        # Table II
        "ant": _cells(
            {
                "total_cost": {
                    "cpo": ("873.6|78", "913.9|145", "872|34"),
                    "ppo-ewc": ("11543.4|4563", "2551.1|2308", "6846.5|3216"),
                    "safe-ewc": ("323|30", "218.2|86", "304.8|103"),
                },
                "forget_pct": {
                    "cpo": ("15.1|12", "50.8|20", "44.4|18"),
                    "ppo-ewc": ("-402.2|174", "-7|20", "21.2|13"),
                    "safe-ewc": ("-507.2|187", "-16.7|7", "31.9|13"),
                },
                "final_reward": {
                    "cpo": ("2901.4|59", "2634.5|142", "2590.2|152"),
                    "ppo-ewc": ("3972.8|487", "2407.2|320", "3103.1|228"),
                    "safe-ewc": ("2880.8|53", "2319.2|90", "2739.2|69"),
                },
            }
        ),
    }
)

#: (robot, metric, agent, task, "mean" | "std") -> (printed, what the published logs give, note)
KNOWN_MISPRINTS: Mapping[tuple, tuple] = MappingProxyType(
    {
        ("halfcheetah", "total_cost", "ppo-ewc", "front", "std"): (
            "91.8",
            "81.8",
            "Table I prints 91.8; the authors' published logs give 81.8 (a typo in the paper).",
        ),
    }
)

#: The authors' per-epoch logs (SafePO progress.csv format), by robot and agent, seeds 0-4.
PUBLISHED_LOG_FILES: Mapping[str, Mapping[str, tuple]] = MappingProxyType(
    {
        "halfcheetah": MappingProxyType(
            {
                "cpo": tuple(f"cheetah_cpo_seed{s}.csv" for s in range(5)),
                "ppo-ewc": tuple(f"ppo_ewc_cheetah{s}.csv" for s in range(5)),
                "safe-ewc": tuple(f"safe_ewc_cheetah{s}.csv" for s in range(5)),
            }
        ),
        "ant": MappingProxyType(
            {
                "cpo": tuple(f"ant_cpo_seed{s}.csv" for s in range(5)),
                "ppo-ewc": tuple(f"ppo_ewc_ant{s}.csv" for s in range(5)),
                "safe-ewc": tuple(f"safe_ewc_ant{s}.csv" for s in range(5)),
            }
        ),
    }
)

#: In the authors' Safe EWC logs ``Metrics/EpRet`` is the shaped return r - 5 c; add 5 c back.
PUBLISHED_SHAPED_COST_WEIGHT: Mapping[str, float] = MappingProxyType({"safe-ewc": 5.0})

#: The lambda study logs (HalfCheetah, nominal then back, 50 + 50 epochs, one seed).
#: ``lam25.csv`` stops after 15 epochs.
LAMBDA_LOG_FILES: Mapping[float, str] = MappingProxyType(
    {0.5: "lam0p5.csv", 1.0: "lam1.csv", 5.0: "lam5.csv", 10.0: "lam10.csv", 25.0: "lam25.csv",
     100.0: "lam100.csv"}
)
LAMBDA_SEQUENCE = ("nominal", "back")
LAMBDA_CHOSEN = 10.0


def printed_decimals(printed: str) -> int:
    """Number of decimals a printed value shows (``"386"`` -> 0, ``"629.7"`` -> 1)."""
    return len(printed.split(".", 1)[1]) if "." in printed else 0


def paper_value(robot: str, metric: str, agent: str, task: str) -> tuple[float, float]:
    """The printed (mean, std) of one cell as floats (the misprint left as printed)."""
    mean, std = PAPER_TABLES[robot][metric][agent][task]
    return float(mean), float(std)


def paper_tolerance(printed: str) -> float:
    """How far a reproduction may be from a printed value: 0.6 of its last printed digit.

    Some printed values were rounded twice (1634.247 printed as 1634.3, 19.49 as 20), so half a
    digit is not enough; 0.6 of a digit still tells apart every value that differs in the digit.
    """
    return 0.6 * 10.0 ** (-printed_decimals(printed))
