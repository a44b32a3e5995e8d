"""The committed few-shot seeds are the documented ones and never overlap."""

from metacontroller.model.data.splits import DEMO_SEEDS, default_splits, load_splits
from metacontroller.model.eval.random_baseline import RANDOM_SEED_BASE


def test_committed_splits_match_the_code() -> None:
    assert load_splits() == default_splits()


def test_seed_sets_are_disjoint() -> None:
    s = load_splits()
    evaluation, selection = set(s.eval_seeds), set(s.selection_seeds)
    assert len(evaluation) == 20 and len(selection) == 10
    assert not evaluation & selection
    for seeds in (evaluation, selection):
        assert not seeds & set(DEMO_SEEDS)
        assert max(seeds) < RANDOM_SEED_BASE
    assert set(s.three_shot) <= set(s.five_shot) and len(s.five_shot) == 5 and len(s.three_shot) == 3
    assert max(s.five_shot) < s.min_demos
