import torch

from sadrl.episode_stats import first_ending, first_episode, lane_change_events


def test_first_episode_ends_at_the_first_done():
    done = torch.tensor([[False, True, False, True], [False, False, False, False], [True, False, False, False]])
    assert first_episode(done).tolist() == [[True, True, False, False], [True] * 4, [True, False, False, False]]


def test_first_ending_is_the_code_at_the_first_done_step():
    done = torch.tensor([[False, True, False, True], [False, False, False, False], [True, False, True, False]])
    code = torch.tensor([[0, 2, 0, 3], [0, 0, 0, 0], [1, 0, 4, 0]])
    assert first_ending(done, code).tolist() == [2, 0, 1]


def test_lane_change_events_by_hand():
    # row 0: a change left (two steps), done, then a change right that is aborted (flips to +1), still running.
    # row 1: a change already running at the reset is not a start; it ends; nothing else.
    # row 2: a change that starts after the episode's last counted step does not count.
    direction = torch.tensor([[1, 1, 0, -1, -1, 1, 1],
                              [1, 0, 0, 0, 0, 0, 0],
                              [0, 0, 0, 0, 0, -1, -1]])
    steps = torch.tensor([[True] * 7, [True] * 7, [True] * 5 + [False] * 2])
    started, aborted, changing = lane_change_events(direction, torch.tensor([0, 1, 0]), steps)
    assert started.tolist() == [2, 0, 0]
    assert aborted.tolist() == [1, 0, 0]
    assert changing.tolist() == [True, False, False]


def test_a_rollout_counts_the_lane_change_a_policy_makes():
    from sadrl.modules.baselines import ConstantOption, maintain_policy
    from sadrl.episode_stats import greedy_rollout
    from tests.scenarios import bank, free_road_goal

    b = bank(free_road_goal(speed=20.0, horizon=60, lane=1), free_road_goal(speed=20.0, horizon=60, lane=1))
    counts = {}
    for name, policy in (("left", ConstantOption("change_left/maintain")), ("keep", maintain_policy())):
        td = greedy_rollout(policy, b)
        steps = first_episode(td["next", "done"][..., 0])
        counts[name] = lane_change_events(td["next", "pilot", "direction"], td["pilot", "direction"][:, 0], steps)
    started, aborted, _ = counts["left"]
    # from the middle of three lanes: one change into the left lane, then none (no lane beyond it)
    assert started.tolist() == [1, 1] and aborted.tolist() == [0, 0]
    assert counts["keep"][0].tolist() == [0, 0]
