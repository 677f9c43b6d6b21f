"""The paper's own numbers and claims, as data, for ``pdo report`` to print beside ours.

Jiang et al., *Phasic Diversity Optimization for Population-Based Reinforcement Learning*,
section "Simulation results". Only Table I (the dogfight, M = 5) gives numbers; the MuJoCo
figure and the ablation are curves, so for those only the claims of the text are kept.

    from .paper_results import PAPER_TABLES, canonical_method
    PAPER_TABLES["dogfight_table1"].values["pdo"]["qd_score"]   # 39201
    canonical_method("DSE-UCB")                                  # "dse_ucb"

Metric names are those of ``summary.json``'s ``stats`` (``max_fitness``, ``qd_score``,
``num_elites``, ...): the paper's "Coverage" is ``num_elites``, its footnote says "Coverage refers
to the total number of agents in the archive" (20.2 for PBT: of its 10 x 10 = 100 cells).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

#: our method names (a config's ``method``) -> the paper's spelling
METHOD_LABELS: dict[str, str] = {
    "ppo": "PPO", "ppg": "PPG", "pbt": "PBT", "dvd": "DvD", "dse_ucb": "DSE-UCB", "edo_cs": "EDO-CS",
    "pdo": "PDO", "ddes": "DDES",
}

#: the claims' stand-ins for the entries of an ablation: with diversity (value > 0) and without (0)
WITH_DIVERSITY, WITHOUT_DIVERSITY = "value>0", "value=0"


def canonical_method(name: str | None) -> str | None:
    """``"DSE-UCB"``, ``"dse-ucb"``, ``"dse_ucb"`` -> ``"dse_ucb"``; None for a name the paper does not use."""
    if not name:
        return None
    key = name.strip().lower().replace("-", "_")
    return key if key in METHOD_LABELS else None


def method_label(name: str) -> str:
    """The paper's spelling of a method, or the name as given."""
    key = canonical_method(name)
    return METHOD_LABELS[key] if key else name


@dataclass(frozen=True)
class Claim:
    """One ordering the paper's text states.

    ``kind="above"``: each of ``subjects`` has a higher ``metric`` than each of ``over`` (``over``
    empty: than every other method of the experiment); checked per seed, seeds paired by number.
    ``kind="trend"``: ``metric`` falls (``sign=-1``) or rises (``+1``) with the ablation's value.
    ``tasks``: the task names the claim is about (matched by prefix, e.g. "hopper"); None: any.
    """

    text: str  # the paper's words
    metric: str
    kind: Literal["above", "trend"] = "above"
    subjects: tuple[str, ...] = ()
    over: tuple[str, ...] = ()
    sign: int = 0
    tasks: tuple[str, ...] | None = None
    where: str = ""  # where in the paper


@dataclass(frozen=True)
class PaperTable:
    key: str
    caption: str
    setting: str  # what the paper's numbers come from (population, seeds, budget, archive)
    metrics: tuple[str, ...]  # the rows, as summary stats names
    values: dict[str, dict[str, float]]  # canonical method -> metric -> value (mean over the paper's seeds)
    claims: tuple[Claim, ...] = field(default_factory=tuple)


TABLE1_TEXT = "Table I's text (dogfight)"

DOGFIGHT_TABLE1 = PaperTable(
    key="dogfight_table1",
    caption="Table I: results for the compared algorithms in the dogfight task (M = 5)",
    setting="M = 5 learners, 5 seeds, 3e6 env steps per learner, a 10 x 10 MAP-Elites grid over (mean elevator, "
            "mean roll); the paper gives means only, no spread",
    metrics=("max_fitness", "qd_score", "num_elites"),
    values={
        "pbt": {"max_fitness": 968, "qd_score": 21032, "num_elites": 20.2},
        "dvd": {"max_fitness": 575, "qd_score": 30043, "num_elites": 33.0},
        "dse_ucb": {"max_fitness": 634, "qd_score": 35724, "num_elites": 40.0},
        "edo_cs": {"max_fitness": 682, "qd_score": 23731, "num_elites": 23.2},
        "pdo": {"max_fitness": 972, "qd_score": 39201, "num_elites": 50.8},
    },
    claims=(
        Claim("the PDO algorithm exhibits the highest maximum fitness ... among all compared methods",
              "max_fitness", subjects=("pdo",), where=TABLE1_TEXT),
        Claim("the PDO algorithm exhibits the highest ... coverage ... among all compared methods",
              "num_elites", subjects=("pdo",), where=TABLE1_TEXT),
        Claim("the PDO algorithm exhibits the highest ... quality diversity scores among all compared methods",
              "qd_score", subjects=("pdo",), where=TABLE1_TEXT),
        Claim("In terms of the maximum fitness metric, the PDO algorithm slightly outperformed the PBT algorithm",
              "max_fitness", subjects=("pdo",), over=("pbt",), where=TABLE1_TEXT),
    ),
)

PAPER_TABLES: dict[str, PaperTable] = {DOGFIGHT_TABLE1.key: DOGFIGHT_TABLE1}

MUJOCO_TEXT = "the MuJoCo figure's text"
#: the MuJoCo figure's claims, about the final return of the best agent (``final_best``)
CURVES_CLAIMS: tuple[Claim, ...] = (
    Claim("the population-based algorithm demonstrates significantly better performance compared to the baseline "
          "the PPG algorithm", "final_best", subjects=("pbt", "pdo", "dvd", "dse_ucb", "edo_cs", "ddes"),
          over=("ppg",), where=MUJOCO_TEXT),
    Claim("The final cumulative reward of the PDO algorithm surpasses other diversity-enhanced RL techniques in the "
          "Ant-v3, Hopper-v3, and Humanoid-v3 environments", "final_best", subjects=("pdo",),
          over=("dvd", "dse_ucb", "ddes"), tasks=("ant", "hopper", "humanoid"), where=MUJOCO_TEXT),
)

ABLATION_TEXT = "the ablation's text (dogfight)"
#: the ablation's claims; its entries are told apart by their value (diversity epochs; 0 is PBT)
ABLATION_CLAIMS: tuple[Claim, ...] = (
    Claim("the PDO algorithm significantly outperforms the ablated PBT algorithm in terms of coverage range",
          "num_elites", subjects=(WITH_DIVERSITY,), over=(WITHOUT_DIVERSITY,), where=ABLATION_TEXT),
    Claim("the PDO algorithm significantly outperforms the ablated PBT algorithm in terms of ... QD-score",
          "qd_score", subjects=(WITH_DIVERSITY,), over=(WITHOUT_DIVERSITY,), where=ABLATION_TEXT),
    Claim("a negative correlation between the quantity of diversity and the minimum fitness", "min_fitness",
          kind="trend", sign=-1, where=ABLATION_TEXT),
)
