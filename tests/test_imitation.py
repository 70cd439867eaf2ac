"""The warm start: discounted returns by hand, the teacher's labels, the fit, and the trainers' use of it."""

import pytest
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from sadrl.modules.baselines import RuleBasedDriver
from sadrl.modules.hierarchy import make_env
from sadrl.modules.networks import make_option_actor, make_value_network
from sadrl.trainers.checkpoints import load_checkpoint
from sadrl.trainers.compose import compose_config
from sadrl.trainers.imitation import clone_prior, discounted_returns, imitate, kl_to_prior, teacher_rollout
from tests.test_trainers import config, train


def test_discounted_returns_by_hand():
    reward = torch.tensor([[0.0, 0.0, 1.0, 0.0, -1.0], [0.0, 0.0, 0.0, 0.0, 0.0]])
    done = torch.tensor([[False, False, True, False, True], [False, False, False, False, False]])
    ret, finished = discounted_returns(reward, done, 0.5)
    # Row 0: an episode of three steps ending with +1, then one of two ending with -1.
    assert torch.allclose(ret[0], torch.tensor([0.25, 0.5, 1.0, -0.5, -1.0]))
    assert finished[0].all()
    # Row 1: an episode that does not end within the rollout.
    assert torch.equal(ret[1], torch.zeros(5)) and not finished[1].any()
    ret, finished = discounted_returns(torch.tensor([[1.0, 1.0, 1.0]]), torch.tensor([[False, True, False]]), 0.9)
    assert torch.allclose(ret, torch.tensor([[1.9, 1.0, 1.0]])) and finished.tolist() == [[True, True, False]]


@pytest.fixture(scope="module")
def teacher_data():
    from sadrl.scenarios.builders import random_traffic_bank

    torch.manual_seed(0)
    env, pilot = make_env(random_traffic_bank(8, seed=1), batch_size=8, seed=0)
    return env, teacher_rollout(env, pilot, RuleBasedDriver(), 1600, 0.99)


def test_the_teachers_labels_are_the_options_it_executed_and_the_shield_allowed(teacher_data):
    _, data = teacher_data
    assert data.shape[0] == 1600  # the rule-based driver decides at every step
    label, mask = data.get("label"), data.get("action_mask")
    assert mask.gather(-1, label[:, None]).all()  # every label is an allowed option
    assert len(label.unique()) > 1  # it does more than one thing on these scenarios


def test_the_fit_makes_the_actor_choose_as_the_teacher(teacher_data):
    env, data = teacher_data
    torch.manual_seed(0)
    actor, critic = make_option_actor(env), make_value_network(env)

    def agreement():
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            chosen = actor(data.select("observation", "action_mask").clone()).get("option")
        return (chosen == data.get("label")).float().mean().item()

    before = agreement()
    figures = imitate(actor, critic, data, epochs=30, minibatch_size=256, lr=3e-3)
    assert agreement() > max(0.8, before + 0.2)
    assert abs(figures["pretrain/accuracy"] - agreement()) < 0.1
    finished = data.get("finished")
    with torch.no_grad():
        value = critic(data.select("observation").clone()).get("state_value")[..., 0]
    error = ((value - data.get("return"))[finished] ** 2).mean()
    baseline = ((data.get("return")[finished] - data.get("return")[finished].mean()) ** 2).mean()
    assert error < baseline  # the critic explains part of the returns' spread


def test_in_dagger_the_student_drives_and_the_teacher_labels():
    from sadrl.modules.shield import safest_allowed
    from sadrl.scenarios.builders import random_traffic_bank

    torch.manual_seed(1)
    env, pilot = make_env(random_traffic_bank(8, seed=1), batch_size=8, seed=0)
    student = make_option_actor(env)  # untrained: it drives unlike the teacher
    data = teacher_rollout(env, pilot, RuleBasedDriver(), 800, 0.99, student=student)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        driven = student(data.select("observation", "action_mask").clone()).get("option")
    asked = RuleBasedDriver()(data.select("observation", "action_mask").clone()).get("option")
    teacher = safest_allowed(asked, data.get("action_mask"))
    assert torch.equal(data.get("label"), teacher)  # the teacher's choice where the student drove
    assert (driven != teacher).float().mean() > 0.2  # ... which is not what the student chose there
    assert data.get("action_mask").gather(-1, data.get("label")[:, None]).all()



def test_in_dagger_a_scenario_teacher_labels_the_states_the_student_reached():
    from sadrl.modules.options import option_index
    from sadrl.modules.shield import safest_allowed
    from sadrl.scenarios.builders import random_traffic_bank
    from sadrl.trainers.teachers import ScenarioOption

    torch.manual_seed(1)
    env, pilot = make_env(random_traffic_bank(8, seed=1), batch_size=8, seed=0)
    left = option_index("change_left", "maintain")
    teacher = ScenarioOption(torch.full((8,), left), RuleBasedDriver())  # reads the scenario of each state
    data = teacher_rollout(env, pilot, teacher, 800, 0.99, student=make_option_actor(env))
    want = safest_allowed(torch.full_like(data.get("label"), left), data.get("action_mask"))
    assert torch.equal(data.get("label"), want) and (want == left).any() and (want != left).any()


def test_a_relabelled_rollout_keeps_its_share_of_states_and_takes_the_labels_named_for_them():
    from sadrl.modules.options import option_index
    from sadrl.modules.shield import safest_allowed
    from sadrl.scenarios.builders import random_traffic_bank

    torch.manual_seed(1)
    env, pilot = make_env(random_traffic_bank(8, seed=1), batch_size=8, seed=0)
    right = option_index("change_right", "maintain")
    seen = {}

    def relabel(states):  # change right in the states of even scenarios, nothing named in the others
        seen["keys"] = set(states.keys())
        scen = states.get(("state", "scenario")).reshape(-1)
        return torch.where(scen % 2 == 0, right, -1)

    stats = {}
    data = teacher_rollout(env, pilot, RuleBasedDriver(), 800, 0.99, stats=stats, relabel=relabel, share=0.25)
    assert data.shape[0] == 200  # a quarter of the 800 decisions
    assert {"state", "pilot", "observation", "action_mask"} <= seen["keys"]  # it judged from whole states
    full = teacher_rollout(env, pilot, RuleBasedDriver(), 800, 0.99, stats={})
    assert not torch.equal(data.get("label"), full.get("label")[:200])
    mask = data.get("action_mask")
    named = safest_allowed(torch.full_like(data.get("label"), right), mask)
    # where it named an option, the shield's nearest allowed one; elsewhere the teacher's own (an allowed one)
    even = (data.get("label") == named)
    assert even.float().mean() > 0.4 and mask.gather(-1, data.get("label")[:, None]).all()
    assert 0.0 < stats["pretrain/relabelled"] < 1.0 and 0.0 < stats["pretrain/relabel_changed"] <= stats["pretrain/relabelled"]


@pytest.mark.slow
def test_a_run_from_the_best_option_teacher_logs_its_picks(tmp_path):
    last = train(config(tmp_path, "collector.total_frames=320", "logger.backend=csv", "seed=5",
                        "pretrain.teacher=best-option", "pretrain.frames=1600", "pretrain.epochs=2",
                        "pretrain.dagger_rounds=1"))
    picks = {k: v for k, v in last.items() if k.startswith("pretrain/teacher_picks/")}
    assert len(picks) == 6 and sum(picks.values()) + last["pretrain/teacher_unsolved"] == pytest.approx(1.0)
    assert last["pretrain/frames"] == 3200 and 0.0 <= last["pretrain/accuracy"] <= 1.0

@pytest.mark.parametrize("algo", ["a2c", "ppo"])
def test_a_run_with_a_teacher_starts_from_it_and_logs_the_fit(tmp_path, algo):
    common = ("collector.total_frames=320", "logger.backend=csv", "seed=5", "eval.interval_frames=320")
    last = train(config(tmp_path, *common, "pretrain.teacher=rule-based", "pretrain.frames=1600",
                        "pretrain.epochs=2", "pretrain.dagger_rounds=1", f"checkpoint.path={tmp_path}/warm.pt",
                        name=algo), algo)
    # The teacher's 1600 frames, then the student's 1600 (flat on a2c's config: 1 s options, fewer decisions).
    assert last["pretrain/frames"] == 3200 and 1600 < last["pretrain/decisions"] < 3200
    assert 0.0 <= last["pretrain/accuracy"] <= 1.0 and last["frames"] == 320  # teacher frames not counted
    assert list((tmp_path / "runs").rglob("pretrain/accuracy.csv"))
    train(config(tmp_path, *common, f"checkpoint.path={tmp_path}/cold.pt", name=algo), algo)
    warm, cold = load_checkpoint(tmp_path / "warm.pt")["actor"], load_checkpoint(tmp_path / "cold.pt")["actor"]
    assert not all(torch.equal(warm[k], cold[k]) for k in warm)


def test_a_run_taught_by_the_rule_based_driver_and_the_search_logs_what_each_solved(tmp_path):
    # Random traffic, which the rule-based driver solves throughout: no plan is needed (the mixing
    # itself: tests/test_teachers.py).
    last = train(config(tmp_path, "collector.total_frames=320", "logger.backend=csv", "seed=5",
                        "pretrain.teacher=rule-based+search", "pretrain.frames=6400", "pretrain.epochs=1",
                        f"checkpoint.path={tmp_path}/taught.pt"), "a2c")
    solved, planned = last["pretrain/teacher_rule_solved"], last["pretrain/teacher_planned"]
    assert solved == 1.0 and planned == 0.0
    assert last["pretrain/teacher_goal_share"] > 0.5 and last["pretrain/teacher_episodes"] > 0
    assert last["pretrain/frames"] == 6400 and last["frames"] == 320


def test_the_kl_to_the_clone_by_hand(teacher_data):
    env, data = teacher_data
    torch.manual_seed(2)
    actor, other = make_option_actor(env), make_option_actor(env)
    part = data[:64]
    same = clone_prior(_cfg_with_kl(), actor, None)
    assert same is not actor and not any(p.requires_grad for p in same.parameters())
    assert kl_to_prior(same, actor, part).item() == pytest.approx(0.0, abs=1e-6)
    with torch.no_grad():
        p = same.get_dist(part.select("observation", "action_mask").clone()).probs
        q = other.get_dist(part.select("observation", "action_mask").clone()).probs
    mask = part.get("action_mask")
    by_hand = sum(float(p[i, j] * (p[i, j].log() - q[i, j].log())) for i in range(64) for j in range(12) if mask[i, j]) / 64
    kl = kl_to_prior(same, other, part)
    assert kl.item() == pytest.approx(by_hand, rel=1e-4) and kl.item() > 0
    kl.backward()  # the gradient reaches the actor, not the frozen clone
    assert any(p.grad is not None for p in other.parameters()) and all(p.grad is None for p in same.parameters())


def _cfg_with_kl():
    from sadrl.trainers.compose import typed
    from sadrl.trainers.config import A2CConfig

    return typed(compose_config("a2c_scratch", ["pretrain.teacher=rule-based", "pretrain.kl_coeff=1"]), A2CConfig)


@pytest.mark.slow
def test_the_kl_term_keeps_the_trained_actor_near_its_clone_and_survives_a_resume(tmp_path):
    common = ("logger.backend=csv", "seed=3", "optim.lr=0.01", "pretrain.teacher=rule-based",
              "pretrain.frames=1600", "pretrain.epochs=2")
    runs = {}
    for name, coeff in (("free", 0.0), ("near", 3.0)):
        last = train(config(tmp_path, *common, "collector.total_frames=1280", f"pretrain.kl_coeff={coeff}",
                            f"checkpoint.path={tmp_path}/{name}.pt", f"logger.name={name}"))
        runs[name] = load_checkpoint(tmp_path / f"{name}.pt")
    assert "prior" not in runs["free"] and "train/loss_kl_to_clone" in last
    env, data = _env_and_teacher_data()
    clone, free, near = make_option_actor(env), make_option_actor(env), make_option_actor(env)
    clone.load_state_dict(runs["near"]["prior"])
    free.load_state_dict(runs["free"]["actor"])
    near.load_state_dict(runs["near"]["actor"])
    with torch.no_grad():
        assert kl_to_prior(clone, near, data) < 0.5 * kl_to_prior(clone, free, data)
    # A resumed run keeps near the same clone: the run cut in two is the whole run.
    train(config(tmp_path, *common, "collector.total_frames=640", "pretrain.kl_coeff=3.0",
                 f"checkpoint.path={tmp_path}/cut.pt", "logger.name=cut"))
    train(config(tmp_path, *common, "collector.total_frames=1280", "pretrain.kl_coeff=3.0",
                 f"checkpoint.path={tmp_path}/cut.pt", "logger.name=cut", f"resume={tmp_path}/cut.pt"))
    cut = load_checkpoint(tmp_path / "cut.pt")
    for key in ("prior", "actor"):
        assert all(torch.equal(cut[key][k], runs["near"][key][k]) for k in cut[key]), key


def _env_and_teacher_data():
    from sadrl.scenarios.builders import random_traffic_bank

    torch.manual_seed(0)
    env, pilot = make_env(random_traffic_bank(8, seed=4), batch_size=8, seed=0)
    return env, teacher_rollout(env, pilot, RuleBasedDriver(), 800, 0.99)


def test_the_warm_start_moves_a_progress_bar_through_its_steps(monkeypatch):
    import io

    import sadrl.io
    from sadrl.scenarios.builders import random_traffic_bank
    from sadrl.trainers.compose import typed
    from sadrl.trainers.config import A2CConfig
    from sadrl.trainers.imitation import warm_start

    monkeypatch.setattr(sadrl.io, "LOG_REFRESH", (0.0, 0.0))  # a log's bar draws at once, not after a minute
    cfg = typed(compose_config("a2c_scratch", ["pretrain.teacher=rule-based", "pretrain.frames=160", "pretrain.epochs=1",
                                               "pretrain.dagger_rounds=1"]), A2CConfig)
    env, pilot = make_env(random_traffic_bank(4, seed=2), batch_size=4, seed=0)
    out = io.StringIO()
    figures = warm_start(cfg, env, pilot, make_option_actor(env), make_value_network(env), stream=out)
    text = out.getvalue()
    # The teacher's rollout and fit, then the round's: four steps, the last one named.
    assert figures["pretrain/frames"] == 320 and "warm start" in text and "4/4" in text
    assert "DAgger round 1: fitted" in text


@pytest.mark.parametrize("overrides, message", [
    (["pretrain.teacher=expert"], "pretrain.teacher must be one of none, rule-based"),
    (["pretrain.teacher=rule-based", "hierarchy=false"], "pretrain.teacher needs hierarchy=true"),
    (["pretrain.frames=0"], "pretrain.frames must be a whole number >= 1"),
    (["pretrain.dagger_rounds=-1"], "pretrain.dagger_rounds must be >= 0"),
    (["pretrain.teacher=rule-based+search", "pretrain.dagger_rounds=1"], "dagger_rounds must be 0 with teacher"),
    (["pretrain.kl_coeff=1"], "kl_coeff needs a teacher"),
    (["pretrain.teacher=rule-based", "pretrain.kl_coeff=-1"], "kl_coeff must be >= 0"),
    (["pretrain.teacher=best-option-from-state", "pretrain.label_share=0"], "label_share must be in"),
    (["pretrain.teacher=rule-based", "pretrain.any_option=true"], "any_option needs teacher best-option"),
    (["pretrain.teacher=best-option", "scenarios.source=stream"], "needs a fixed training set, not scenarios.source=stream"),
])
def test_bad_warm_start_settings_stop_before_training(tmp_path, overrides, message):
    from sadrl.trainers.compose import typed
    from sadrl.trainers.config import A2CConfig

    with pytest.raises(ValueError, match=message):
        typed(compose_config("a2c_scratch", overrides), A2CConfig)


def test_in_dagger_each_state_is_labelled_with_every_option_that_works_in_its_scenario():
    from sadrl.modules.options import NUM_OPTIONS, option_index
    from sadrl.modules.shield import safest_allowed
    from sadrl.scenarios.builders import random_traffic_bank
    from sadrl.trainers.teachers import ScenarioOption

    torch.manual_seed(1)
    env, pilot = make_env(random_traffic_bank(8, seed=1), batch_size=8, seed=0)
    left, right = option_index("change_left", "maintain"), option_index("change_right", "maintain")
    working = torch.zeros(8, NUM_OPTIONS, dtype=torch.bool)
    working[:, left] = True  # left works in every scenario, right in the odd ones too
    working[1::2, right] = True
    teacher = ScenarioOption(torch.full((8,), left), RuleBasedDriver(), working=working)
    data = teacher_rollout(env, pilot, teacher, 800, 0.99, student=make_option_actor(env), any_option=True)
    mask, label, sets = data.get("action_mask"), data.get("label"), data.get("label_set")
    to_left = safest_allowed(torch.full_like(label, left), mask)
    to_right = safest_allowed(torch.full_like(label, right), mask)
    assert sets.gather(-1, label[:, None]).all() and sets.gather(-1, to_left[:, None]).all()
    assert (sets & ~mask).sum() == 0  # only options the shield allows there
    two = sets.sum(-1) == 2
    assert two.any() and (sets.sum(-1) <= 2).all()
    # where a state's set holds two options, they are the nearest allowed to left and to right
    assert (to_left[two] != to_right[two]).all()
    assert sets[two].gather(-1, to_right[two][:, None]).all()


def test_a_fit_to_label_sets_takes_any_option_of_the_set_as_right():
    # One observation, labelled alternately with two options that both work there: cross-entropy
    # to single labels can do no better than half of each; to the set, it puts its mass on the set.
    from tensordict import TensorDict

    env, _ = _env_and_teacher_data()
    actor, critic = make_option_actor(env, hidden=(16,)), make_value_network(env, hidden=(16,))
    _, data = _env_and_teacher_data()
    one = data[:1].expand(256).clone()
    label = torch.tensor([2, 6]).repeat(128)
    one.set("label", label)
    one.get("action_mask")[:] = True
    fit = lambda d: imitate(actor, critic, d, 60, 64, 0.01)  # noqa: E731
    single = fit(one.clone())
    assert single["pretrain/accuracy"] < 0.6 and single["pretrain/cross_entropy"] > 0.6  # log 2 = 0.69 at best
    sets = torch.zeros(256, 12, dtype=torch.bool)
    sets[:, [2, 6]] = True
    both = TensorDict({**{k: one.get(k) for k in ("observation", "action_mask", "label", "return", "finished")},
                       "label_set": sets}, batch_size=[256])
    figures = fit(both)
    assert figures["pretrain/accuracy"] == 1.0 and figures["pretrain/cross_entropy"] < 0.05
    with torch.no_grad():
        probs = actor.get_dist(both[:1].clone()).probs[0]
    assert float(probs[[2, 6]].sum()) > 0.95
