"""The search's plans as a teacher: a plan driven in the env reaches the goal the search found,
its lane change is requested at its start time and once, and the rule-based driver keeps the
scenarios it solves."""

import pytest
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from sadrl.envs.metrics import Termination
from sadrl.modules.baselines import maintain_policy
from sadrl.modules.hierarchy import hierarchical_policy, make_env
from sadrl.modules.options import KEEP_LANE, split_option
from sadrl.trainers.teachers import PlanDriver, rule_based_with_search
from sadrl.scenarios.builders import follow_lane, make_bank
from sadrl.scenarios.search import PLANS, Plan, search

from .scenarios import free_road_goal, stopped_car_ahead

GOAL = int(Termination.GOAL_REACHED)


def _episodes(bank, driver, steps):
    """One episode of each scenario of ``bank`` (sub-env i plays scenario i): the rollout and each row's ending."""
    env, pilot = make_env(bank, batch_size=bank.batch_size[0])
    env.base_env.fix_scenarios(torch.arange(bank.batch_size[0]))
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        td = env.rollout(steps, hierarchical_policy(driver, pilot), break_when_any_done=False)
    done, code = td["next", "done"][..., 0], td["next", "termination"]
    first = done.float().argmax(1)
    return td, code.gather(1, first[:, None])[:, 0]


def test_a_plan_driven_in_the_env_reaches_the_goal_where_its_fallback_does_not():
    bank = make_bank([stopped_car_ahead(gap=60.0, horizon=400), free_road_goal(goal=(150.0, 250.0))]).validate()
    found = search(bank)
    assert PLANS[found.plan[0].item()].lane != 0  # only a lane change passes the stopped car
    plans = torch.tensor([found.plan[0].item(), -1])  # the free road: the fallback (maintain) drives
    _, alone = _episodes(bank, maintain_policy(), 400)
    _, taught = _episodes(bank, PlanDriver(plans, maintain_policy(), 0.1), 400)
    assert alone[0] != GOAL and alone[1] == GOAL  # maintain (braked by the shield) stops behind the car
    assert taught.tolist() == [GOAL, GOAL]


def test_a_plans_lane_change_is_asked_for_from_its_start_until_the_pilot_begins_it():
    bank = make_bank([free_road_goal(goal=(400.0, 500.0), horizon=300)]).validate()
    late_left = PLANS.index(Plan(-1, 3.0, "maintain"))
    td, _ = _episodes(bank, PlanDriver(torch.tensor([late_left]), maintain_policy(), 0.1), 60)
    lateral = split_option(td["option"][0])[0]  # what the driver asked for at each step
    asked = (lateral != KEEP_LANE).nonzero()[:, 0].tolist()
    assert asked == [30]  # at 3.0 s, until the pilot has begun it: the step it was asked
    assert (td["next", "pilot", "direction"][0, 31:45] != 0).all()  # the change runs on after the request


def test_the_rule_based_driver_keeps_its_scenarios_and_the_search_fills_the_rest():
    # A stopped car ahead and a crawling one in the left lane, where the rule-based driver turns
    # (it comes to a standstill there), beside a free road it solves.
    blocked = stopped_car_ahead(gap=60.0, horizon=400)
    blocked.tracks.append(follow_lane(blocked.lanes[0], 110.0, 3.0, blocked.horizon + 1, blocked.dt))
    bank = make_bank([free_road_goal(goal=(150.0, 250.0)), blocked]).validate()
    env, pilot = make_env(bank, batch_size=2)
    teacher, figures = rule_based_with_search(env, pilot)
    from sadrl.evaluate import evaluate
    from sadrl.modules.baselines import RuleBasedDriver

    rule = evaluate(RuleBasedDriver(), bank).codes
    assert rule.tolist() == [GOAL, int(Termination.STANDSTILL)]
    assert (teacher.plans >= 0).tolist() == [False, True]  # a plan only where the rule-based driver fails
    assert figures["pretrain/teacher_rule_solved"] == 0.5 and figures["pretrain/teacher_planned"] == 0.5
    _, ends = _episodes(bank, teacher, 400)
    assert ends.tolist() == [GOAL, GOAL]


def test_the_best_option_teacher_picks_the_first_constant_option_that_reaches_the_goal():
    from sadrl.modules.options import option_index
    from sadrl.trainers.teachers import CONSTANT_OPTIONS, best_constant_option

    free = free_road_goal(goal=(150.0, 250.0))  # keeping the lane is enough
    right_free = stopped_car_ahead(gap=60.0, horizon=400)  # a stopped car ahead: change lanes
    right_blocked = stopped_car_ahead(gap=60.0, horizon=400)  # ... and a crawling one in the right lane
    right_blocked.tracks.append(follow_lane(right_blocked.lanes[2], 110.0, 3.0, right_blocked.horizon + 1,
                                            right_blocked.dt))
    bank = make_bank([free, right_free, right_blocked]).validate()
    env, pilot = make_env(bank, batch_size=3)
    teacher, figures = best_constant_option(env, pilot)
    names = [option_index(*n.split("/")) for n in ("keep_lane/maintain", "change_right/maintain", "change_left/maintain")]
    assert teacher.options.tolist() == names
    assert figures["pretrain/teacher_unsolved"] == 0.0
    assert [figures[f"pretrain/teacher_picks/{n.replace('/', '_')}"] for n in CONSTANT_OPTIONS[:3]] == pytest.approx([1 / 3] * 3)
    td, ends = _episodes(bank, teacher, 400)
    assert ends.tolist() == [GOAL, GOAL, GOAL]
    assert (td["option"] == teacher.options[:, None]).all()  # it asks for its scenario's option at every step
    # Every option that works, per scenario (pretrain.any_option's labels): keeping the lane only on the
    # free road, changing right not where the right lane is blocked, changing left wherever the car stands.
    works = lambda name: teacher.working[:, option_index(*name.split("/"))].tolist()  # noqa: E731
    assert works("keep_lane/maintain") == [True, False, False]
    assert works("change_right/maintain")[1:] == [True, False]
    assert works("change_left/maintain")[1:] == [True, True]
    assert not teacher.working[:, [option_index("keep_lane", p) for p in ("brake", "hard_brake")]].any()
    assert figures["pretrain/teacher_working_options"] == pytest.approx(float(teacher.working.sum()) / 3)
    # Where no option solves, the fallback drives.
    stuck = teacher.__class__(torch.tensor([-1, names[1], -1]), maintain_policy())
    td, _ = _episodes(bank, stuck, 5)
    assert (td["option"][[0, 2]] == option_index("keep_lane", "maintain")).all() and (td["option"][1] == names[1]).all()


def test_the_rule_based_teacher_with_the_best_option_keeps_the_rule_based_driver_where_it_solves():
    from sadrl.modules.options import option_index
    from sadrl.trainers.teachers import best_constant_option

    blocked = stopped_car_ahead(gap=60.0, horizon=400)  # a crawling car in the left lane: the rule-based driver stops
    blocked.tracks.append(follow_lane(blocked.lanes[0], 110.0, 3.0, blocked.horizon + 1, blocked.dt))
    bank = make_bank([stopped_car_ahead(gap=60.0, horizon=400), blocked]).validate()
    env, pilot = make_env(bank, batch_size=2)
    only_options, _ = best_constant_option(env, pilot)
    teacher, figures = best_constant_option(env, pilot, rule_first=True)
    right = option_index("change_right", "maintain")
    assert only_options.options.tolist() == [right, right]  # both solved by changing right
    assert teacher.options.tolist() == [-1, right]  # the rule-based driver keeps the first (it solves it)
    assert figures["pretrain/teacher_picks/rule_based"] == 0.5
    assert figures["pretrain/teacher_picks/change_right_maintain"] == 0.5
    assert figures["pretrain/teacher_unsolved"] == 0.0
    _, ends = _episodes(bank, teacher, 400)
    assert ends.tolist() == [GOAL, GOAL]


def test_the_options_that_reach_the_goal_are_judged_from_each_state_not_from_the_start():
    # A stopped car 60 m ahead: from the start changing right solves it and keeping the lane does
    # not; once a driver has changed right, keeping the lane solves it too. 3 m behind it at
    # 20 m/s nothing does.
    from sadrl.modules.baselines import ConstantOption
    from sadrl.modules.options import option_index
    from sadrl.trainers.teachers import CONSTANT_OPTIONS, StateOptionLabels

    bank = make_bank([stopped_car_ahead(gap=60.0, horizon=400), stopped_car_ahead(gap=3.0, horizon=400)]).validate()
    td, ends = _episodes(bank, ConstantOption("change_right/maintain"), 400)
    assert ends.tolist() == [GOAL, int(Termination.COLLISION)]
    changing = (td["next", "pilot", "direction"][0] != 0).long()
    begun = int(changing.argmax())
    changed = begun + int((changing[begun:] == 0).long().argmax()) + 5  # a few steps after the change ended
    states = torch.stack([td[0, 0], td[0, changed], td[1, 0]]).exclude("next")
    labels = StateOptionLabels(bank, batch_size=12)  # two states' six options a batch: the last one padded
    solved = labels.solved(states)  # (options, states)
    keep, right = CONSTANT_OPTIONS.index("keep_lane/maintain"), CONSTANT_OPTIONS.index("change_right/maintain")
    assert solved.shape == (len(CONSTANT_OPTIONS), 3)
    assert not solved[keep, 0] and solved[right, 0]
    assert solved[keep, 1]  # on the right lane now: keeping it passes the car
    assert not solved[:, 2].any()
    assert labels(states).tolist() == [option_index("change_right", "maintain"), option_index("keep_lane", "maintain"), -1]
