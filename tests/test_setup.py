"""The trainers' scenario banks: which split of which source each comes from."""

import pytest

from sadrl.trainers.config import ScenariosConfig
from sadrl.trainers.setup import scenario_banks


@pytest.fixture(scope="module")
def train_only(tmp_path_factory):
    import sadrl.scenarios.building as ds

    folder = tmp_path_factory.mktemp("sets") / "train-only"
    ds.build_synthetic_set(folder, {"A": (2, 0)}, seed=0, stream=None, workers=1)
    return folder


def test_a_set_of_training_scenarios_only_trains_with_another_test_source(train_only):
    train, test = scenario_banks(ScenariosConfig(source=str(train_only), test_source="random"))
    assert train.batch_size[0] == 2 and test.batch_size[0] == 8  # its own (empty) test split is not read
    with pytest.raises(FileNotFoundError, match="no scenario files"):  # without one, its test split is missing
        scenario_banks(ScenariosConfig(source=str(train_only)))


def test_kinds_and_count_apply_to_both_splits(train_only):
    train, test = scenario_banks(ScenariosConfig(source=str(train_only), test_source=str(train_only),
                                                 test_split="train", kinds=("A",), count=1))
    assert train.batch_size[0] == test.batch_size[0] == 1
