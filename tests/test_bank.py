"""ScenarioBank.validate names the scenario and the field of every defect."""

import pytest
import torch

from sadrl.envs.bank import BankError
from sadrl.envs.highway import HighwayEnv
from sadrl.scenarios.builders import make_bank, random_traffic_bank

from .scenarios import free_road_goal, stopped_car_ahead


@pytest.fixture
def good():
    return make_bank([free_road_goal(), stopped_car_ahead(), free_road_goal()])


def test_a_good_bank_validates(good):
    assert good.validate() is good
    assert random_traffic_bank(3).validate().veh_x.shape == (3, 24, 201)


def _broken(good, field, fn):
    value = getattr(good, field).clone()
    setattr(good, field, fn(value))
    return good


@pytest.mark.parametrize(
    "field, fn, message",
    [
        ("lane_xy", lambda v: v.index_put_((torch.tensor(1), torch.tensor(0), torch.tensor(3)), torch.tensor([float("nan"), 0.0])), r"lane_xy: NaN or inf at a valid point in scenario\(s\) \[1\]"),
        ("lane_width", lambda v: v.index_put_((torch.tensor(2),), torch.tensor(-3.5)), r"lane_width: width not positive \(or NaN\) in scenario\(s\) \[2\]"),
        ("veh_length", lambda v: v.index_put_((torch.tensor(1), torch.tensor(0)), torch.tensor(-1.0)), r"veh_length: size not positive .* scenario\(s\) \[1\]"),
        ("veh_x", lambda v: v.index_put_((torch.tensor(1), torch.tensor(0), torch.tensor(5)), torch.tensor(float("nan"))), r"veh_x: NaN or inf where the vehicle is valid in scenario\(s\) \[1\]"),
        ("lane_valid", lambda v: v.index_put_((torch.tensor(0),), torch.tensor(False)), r"lane_valid: empty road .* scenario\(s\) \[0\]"),
        ("ego_v", lambda v: v.index_put_((torch.tensor(2),), torch.tensor(float("inf"))), r"ego_v: NaN or inf in scenario\(s\) \[2\]"),
        ("goal_s", lambda v: v.index_put_((torch.tensor(0),), torch.tensor([10.0, 5.0])), r"goal_s: lower bound above upper bound in scenario\(s\) \[0\]"),
        ("dt", lambda v: v.index_put_((torch.tensor(1),), torch.tensor(0.04)), r"dt: differs from scenario 0's dt=0.1.* in scenario\(s\) \[1\]"),
        ("horizon", lambda v: v.index_put_((torch.tensor(2),), torch.tensor(10_000)), r"horizon: exceeds the trajectories .* scenario\(s\) \[2\]"),
    ],
)
def test_defects_are_named(good, field, fn, message):
    with pytest.raises(BankError, match=message):
        _broken(good, field, fn).validate()


def test_mismatched_shape_is_named(good):
    good.veh_y = good.veh_y[:, :, :-1]
    with pytest.raises(BankError, match=r"veh_y: shape \(3, 1, 200\), expected \(3, 1, 201\)"):
        good.validate()


def test_wrong_dtype_is_named(good):
    good.horizon = good.horizon.float()
    with pytest.raises(BankError, match=r"horizon: dtype torch.float32, expected torch.int64"):
        good.validate()


def test_the_env_refuses_a_broken_bank(good):
    good.lane_width[1] = 0.0
    with pytest.raises(BankError, match=r"lane_width.*\[1\]"):
        HighwayEnv(good)
