"""benchmarks/hungry_thirsty_tabular.py: the exploration check behind the Hungry-Thirsty reading of docs/results.md."""

import importlib.util
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "hungry_thirsty_tabular.py"
_spec = importlib.util.spec_from_file_location("hungry_thirsty_tabular", SCRIPT)
tabular = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(tabular)


def test_optimistic_table_with_singh_reward_finds_a_meal_and_a_pessimistic_one_does_not():
    # Seed 1 first eats at step 14685 (docs/results.md); 20k steps leave room for it and for later meals.
    meals, first_meal, _ = tabular.q_learning("singh_optimal", seed=1, n_steps=20_000, q_init=0.0)
    assert meals > 0 and first_meal is not None
    assert tabular.q_learning("singh_optimal", seed=1, n_steps=20_000, q_init=-10.0)[:2] == (0, None)
