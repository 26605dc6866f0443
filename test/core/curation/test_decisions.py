"""The demonstration-level decision helpers of the default variant, on small arrays."""

import numpy as np

from umanip_ros.core.curation import decisions


def test_positions_within_each_demonstration():
    index, length = decisions.positions(np.array([3, 3, 3, 7, 7, 9]))
    assert index.tolist() == [0, 1, 2, 0, 1, 0]
    assert length.tolist() == [3, 3, 3, 2, 2, 1]


def test_each_demonstration_takes_the_choice_it_leaves_the_region_with():
    # 4 arrives with choice 1 and leaves with 0; 7 leaves with 1; 9 has one sample.
    assignment = np.array([1, 1, 1, 1, 0, 0, 0, 1, 1, 0, 1, 1, 1])
    member_eps = np.array([4, 4, 4, 4, 4, 4, 7, 7, 7, 7, 7, 7, 9])
    assert decisions.exit_choices(assignment, member_eps) == {4: 0, 7: 1, 9: 1}
    # with every sample voting, 4 would count as choice 1
    assert decisions.exit_choices(assignment, member_eps, exit_fraction=1.0)[4] == 1
    assert decisions.exit_choices(np.zeros(0), np.zeros(0)) == {}


def test_clusters_are_decided_in_the_order_the_demonstrations_reach_them():
    episodes = np.repeat([0, 1], 10)
    labels = np.full(20, -1)
    labels[[7, 8, 17, 18]] = 0      # late in both demonstrations
    labels[[1, 2, 11]] = 1          # early
    assert decisions.visit_order(labels, episodes) == [1, 0]


def test_clusters_whose_regions_overlap_are_one():
    states = np.array([[0.0, 0.0], [0.1, 0.0], [0.5, 0.0], [0.6, 0.0], [5.0, 0.0]])
    labels = np.array([0, 0, 1, 1, 2])
    assert decisions.merge_overlapping(states, labels, 0.5).tolist() == [0, 0, 0, 0, 1]
    assert decisions.merge_overlapping(states, labels, 0.3).tolist() == [0, 0, 1, 1, 2]


def test_region_is_the_cluster_dilated_by_the_radius():
    states = np.array([[0.0, 0.0], [0.05, 0.0], [0.2, 0.0], [0.0, 0.11], [1.0, 1.0]])
    region = decisions.region_of(states, np.array([0]), np.arange(5), 0.1)
    assert region.tolist() == [0, 1]


def test_longest_run_of_each_demonstration():
    flags = np.array([1, 1, 0, 1, 1, 1, 1, 0, 1], bool)
    episodes = np.array([0, 0, 0, 0, 1, 1, 1, 2, 2])
    # the run of 0's last sample does not continue into 1
    assert decisions.longest_runs(flags, episodes) == {0: 2, 1: 3, 2: 1}


def test_agreement_needs_a_close_neighbour_with_a_close_action():
    from scipy.spatial import cKDTree
    ref_s = np.array([[0.0, 0.0], [0.1, 0.0]])
    ref_a = np.array([[1.0, 0.0], [1.0, 0.0]])
    states = np.array([[0.05, 0.0], [0.05, 0.0], [3.0, 3.0]])
    actions = np.array([[1.1, 0.0], [0.0, 1.0], [1.0, 0.0]])
    agrees = decisions.agreement(states, actions, cKDTree(ref_s), ref_a, 0.2, 0.3)
    assert agrees.tolist() == [True, False, False]
    assert not decisions.agreement(states, actions, None, ref_a, 0.2, 0.3).any()


def test_sweep_keeps_the_backbone_whole_and_what_agrees_with_it():
    # Two demonstrations along x; demonstration 1 turns off the line half way.
    x = np.linspace(0.0, 1.0, 11)
    s0 = np.stack([x, np.zeros(11)], 1)
    s1 = np.stack([x, np.where(x > 0.5, x - 0.5, 0.0)], 1)
    a0 = np.tile([1.0, 0.0], (11, 1))
    a1 = np.where((x > 0.45)[:, None], [1.0, 1.0], [1.0, 0.0])
    states, actions = np.concatenate([s0, s1]), np.concatenate([a0, a1])
    episodes = np.repeat([0, 1], 11)
    keep = np.ones(22, bool)
    drop = decisions.sweep(states, actions, episodes, keep, {1}, radius=0.15, tol=0.3)
    assert keep[:11].all()                                 # the backbone, whole
    assert keep[11:16].all() and not keep[16:].any()       # 1 keeps what agrees with it
    assert drop.tolist() == list(range(16, 22))
    # With a separation, what lies far from the backbone conflicts with nothing and stays.
    keep = np.ones(22, bool)
    decisions.sweep(states, actions, episodes, keep, {1}, radius=0.15, tol=0.3, far={1: 0.3})
    far = s1[:, 1] > 0.3
    assert far.any() and keep[11:][far].all() and not keep[11:][~far & (x > 0.45)].any()
    keep = np.ones(22, bool)
    decisions.sweep(states, actions, episodes, keep, {1}, radius=0.15, tol=0.3,
                    far={1: np.inf})
    assert not keep[16:].any()


def test_a_demonstration_along_a_branch_follows_its_choice():
    x = np.linspace(0.0, 1.0, 21)
    line = lambda y: np.stack([x, np.full(21, y)], 1)          # noqa: E731
    states = np.concatenate([line(0.0), line(1.0), line(0.05), line(1.05)])
    actions = np.concatenate([np.tile([1.0, 0.0], (21, 1)), np.tile([1.0, 1.0], (21, 1)),
                              np.tile([1.0, 0.0], (21, 1)), np.tile([1.0, 1.0], (21, 1))])
    episodes = np.repeat([0, 1, 2, 3], 21)
    keep = np.ones(len(states), bool)
    found = decisions.follower_choices(states, actions, episodes, keep, {0: 0, 1: 1},
                                       radius=0.2, tol=0.3)
    assert found == {2: 0, 3: 1}
