"""The split-network aleatoric uncertainty estimator."""

import numpy as np

from umanip_ros.core.curation.uncertainty import AleatoricUncertainty, frobenius_uncertainty


def test_frobenius_norm_of_the_diagonal_covariance():
    u = frobenius_uncertainty(np.array([[3.0, 4.0], [0.0, 0.0], [1.0, 0.0]]))
    np.testing.assert_allclose(u, [5.0, 0.0, 1.0])


def _conflicting_1d(n=3000, seed=0):
    # x < 0: one consistent action (0.5); x > 0: two equally valid choices, +1 or -1.
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, n)
    y = np.where(x < 0, 0.5, rng.choice([-1.0, 1.0], n)) + rng.normal(0, 0.02, n)
    return x[:, None], y[:, None]


def test_uncertainty_is_high_where_the_demonstrations_conflict():
    x, y = _conflicting_1d()
    est = AleatoricUncertainty(mean_steps=800, variance_steps=800, random_state=0).fit(x, y)
    probe = np.array([[-0.6], [-0.3], [0.3], [0.6]])
    u = est.uncertainty(probe)
    assert u[0] < 0.05 and u[1] < 0.05
    # Two modes at +-1 have variance 1 around their mean 0.
    assert 0.6 < u[2] < 1.4 and 0.6 < u[3] < 1.4
    # The MSE mean head averages the two choices: the failure the paper starts from.
    assert abs(est.predict_mean(probe)[3, 0]) < 0.2
    assert abs(est.predict_mean(probe)[0, 0] - 0.5) < 0.05


def test_mean_head_is_frozen_before_the_variance_head_trains():
    x, y = _conflicting_1d(n=500)
    est = AleatoricUncertainty(mean_steps=50, variance_steps=50).fit(x, y)
    assert all(not p.requires_grad for p in est.network_.mean.parameters())
    assert all(p.requires_grad for p in est.network_.variance_branch.parameters())
    assert np.all(est.variances(x) > 0)  # softplus keeps every variance positive


def test_seeded_fit_is_deterministic():
    x, y = _conflicting_1d(n=500)
    a = AleatoricUncertainty(mean_steps=60, variance_steps=60, random_state=3).fit(x, y)
    b = AleatoricUncertainty(mean_steps=60, variance_steps=60, random_state=3).fit(x, y)
    np.testing.assert_array_equal(a.uncertainty(x), b.uncertainty(x))


def test_the_written_out_nll_is_torchs_gaussian_nll():
    import torch
    from umanip_ros.core.curation.uncertainty import MIN_VARIANCE, gaussian_nll
    g = torch.Generator().manual_seed(0)
    mean, target = torch.randn(100, 2, generator=g), torch.randn(100, 2, generator=g)
    variance = torch.rand(100, 2, generator=g) + MIN_VARIANCE
    expected = torch.nn.GaussianNLLLoss(eps=MIN_VARIANCE)(mean, target, variance)
    torch.testing.assert_close(gaussian_nll(mean, target, variance), expected)


def test_the_nlls_gradient_by_hand_is_the_bits_autograd_gives():
    import torch
    from umanip_ros.core.curation.uncertainty import VarianceNLL, gaussian_nll, variance_of
    g = torch.Generator().manual_seed(0)
    for shape in ((256, 2), (77, 3)):
        # Raw outputs from deep in softplus' linear part to past its threshold (20).
        out = (torch.randn(shape, generator=g) * 8).requires_grad_()
        mean, target = torch.randn(shape, generator=g), torch.randn(shape, generator=g)
        loss = gaussian_nll(mean, target, variance_of(out))
        loss.backward()
        with torch.no_grad():
            torch.testing.assert_close(VarianceNLL.grad(out, mean, target), out.grad,
                                       rtol=0, atol=0)
            assert VarianceNLL.value(out, mean, target) == loss
