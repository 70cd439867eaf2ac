"""The same seeds give the same results: episodes of the baselines and short training runs of every
trainer match the record in ``tests/golden/behaviour.json`` (``python scripts/golden.py`` makes it)."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _golden():
    spec = importlib.util.spec_from_file_location("golden", ROOT / "scripts" / "golden.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


RECORD = json.loads((ROOT / "tests" / "golden" / "behaviour.json").read_text())


def test_baseline_episodes_end_as_recorded():
    import torch

    torch.set_num_threads(1)
    assert _golden().episodes() == RECORD["episodes"]


@pytest.mark.slow
def test_short_training_runs_give_the_recorded_losses_and_weights(tmp_path):
    import torch

    torch.set_num_threads(1)
    got = _golden().training(tmp_path)
    assert got.keys() == RECORD["training"].keys()
    for algo, row in RECORD["training"].items():
        assert got[algo].keys() == row.keys(), algo
        for key, value in row.items():
            assert got[algo][key] == pytest.approx(value, rel=1e-5, abs=1e-7), (algo, key)
