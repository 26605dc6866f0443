"""Aleatoric uncertainty of demonstration data with a split network (paper, Section III-A).

Two branches read the same (normalised) state: the mean branch predicts the action and is trained
first with the mean-squared error, then frozen; the variance branch ends in a softplus, so every
predicted variance is positive, and is trained with the Gaussian negative log-likelihood around the
frozen mean.  Training the halves one after the other is what the paper does for speed and
stability; both converge to the same mean.  The per-dimension variances form a diagonal
covariance whose Frobenius norm is the scalar uncertainty of a sample.

``smoothing`` adds Gaussian noise of that standard deviation to the states the mean branch is
trained on, so that it learns the mean action of a neighbourhood rather than of each path: two
demonstrations a few centimetres apart that act differently are one state with two actions to a
policy trained on them, and the variance branch, trained on the exact states, sees the
difference as uncertainty.  Without it a network tells such paths apart as soon as they are
distinguishable, and a conflict between few demonstrations stays invisible.
"""

import numpy as np
import torch
from torch import nn

from umanip_ros.core.policy import nets
from umanip_ros.core.policy.normalize import check_xy

#: Keeps the NLL finite where the data happen to be exactly consistent.
MIN_VARIANCE = 1e-4


def gaussian_nll(mean, target, variance):
    """Mean Gaussian negative log-likelihood without the constant, as ``nn.GaussianNLLLoss``
    computes it for variances that are never below its ``eps`` (``variance`` adds
    ``MIN_VARIANCE``); written out, since the module's checks cost more than the sum."""
    return 0.5 * (torch.log(variance) + (mean - target) ** 2 / variance).mean()


def variance_of(out):
    """The variance branch's head: softplus of its raw output, plus ``MIN_VARIANCE``."""
    return nn.functional.softplus(out) + MIN_VARIANCE


_softplus_backward = torch.ops.aten.softplus_backward


class VarianceNLL:
    """:func:`gaussian_nll` of the variance branch's raw output around the frozen mean, with its
    gradient written out for ``nets.train``: the operations autograd runs back through
    :func:`variance_of` and :func:`gaussian_nll`, in its order, so the same bits."""

    @staticmethod
    def value(out, mean, target):
        return gaussian_nll(mean, target, variance_of(out))

    @staticmethod
    def grad(out, mean, target):
        variance = variance_of(out)
        # autograd: 0.5 * x.mean() sends 0.5 / numel to each term of x
        scale = torch.full_like(variance, 0.5).div_(variance.numel())
        d_log = scale / variance                                  # log(v)
        d_ratio = ((mean - target) ** 2 / variance).div_(variance).mul_(scale).neg_()   # c / v
        return _softplus_backward(d_log.add_(d_ratio), out, 1.0, 20.0)


class SplitNetwork(nn.Module):
    """Mean branch and softplus variance branch over one set of inputs."""

    def __init__(self, n_in, n_out, hidden=(64, 64)):
        super().__init__()
        self.mean = nets.mlp(n_in, n_out, hidden)
        self.variance_branch = nets.mlp(n_in, n_out, hidden)

    def variance(self, x):
        return variance_of(self.variance_branch(x))

    def forward(self, x):
        return self.mean(x), self.variance(x)


class AleatoricUncertainty:
    """Estimate the aleatoric uncertainty of every (state, action) sample.

    Inputs are expected to be normalised already (see ``umanip_ros.core.policy.normalize``): the
    uncertainty is a variance in the units of the actions it is given.

    Parameters
    ----------
    hidden : tuple of int
        Hidden layer widths of each branch.
    mean_steps, variance_steps : int
        Minibatch steps at most for the MSE phase and the NLL phase (``nets.step_budget``:
        fewer on a small data set).
    batch_size : int
    lr : float
    smoothing : float
        Standard deviation of the noise on the mean branch's training states (normalised state
        units); 0 trains on the exact states, as the paper does.
    random_state : int
    progress : callable, optional
        Passed to ``nets.train``.

    Attributes
    ----------
    network_ : SplitNetwork
    mse_ : float
        Final training MSE of the mean branch.
    nll_ : float
        Final training NLL of the variance branch.
    """

    def __init__(self, hidden=(64, 64), mean_steps=1500, variance_steps=1500, batch_size=512,
                 lr=3e-3, smoothing=0.0, random_state=0, progress=None):
        self.smoothing = smoothing
        self.hidden = hidden
        self.mean_steps = mean_steps
        self.variance_steps = variance_steps
        self.batch_size = batch_size
        self.lr = lr
        self.random_state = random_state
        self.progress = progress

    def fit(self, states, actions, init=None):
        """Train both branches on (states, actions); returns self.

        ``init``, a :class:`SplitNetwork` of the same shape (an earlier fit's ``network_``),
        is where training starts instead of a fresh initialisation: a warm start, which needs
        fewer steps when the data changed little.
        """
        states, actions, _ = check_xy(states, actions)
        gen = nets.seed_everything(self.random_state)
        net = SplitNetwork(states.shape[1], actions.shape[1], tuple(self.hidden))
        if init is not None:
            net.load_state_dict(init.state_dict())
        x, y = nets.to_tensor(states), nets.to_tensor(actions)

        noise = float(self.smoothing)

        def jitter(xb, yb):
            return xb + noise * torch.randn(xb.shape, generator=gen), yb
        self.mse_ = nets.train(net.mean, nets.MSE(), (x, y),
                               nets.step_budget(len(x), self.batch_size, self.mean_steps),
                               self.batch_size, self.lr, gen, self.progress,
                               'uncertainty: mean head (MSE)',
                               augment=jitter if noise > 0 else None)
        for p in net.mean.parameters():
            p.requires_grad_(False)
        with torch.no_grad():
            mu = net.mean(x)
        self.nll_ = nets.train(net.variance_branch, VarianceNLL(), (x, mu, y),
                               nets.step_budget(len(x), self.batch_size, self.variance_steps),
                               self.batch_size, self.lr, gen,
                               self.progress, 'uncertainty: variance head (NLL)')
        self.network_ = net
        return self

    def variances(self, states):
        """Per-dimension predicted variances, shape (N, da)."""
        states = np.asarray(states, dtype=np.float64)
        with torch.no_grad():
            out = [self.network_.variance(nets.to_tensor(states[i:i + 65536])).numpy()
                   for i in range(0, len(states), 65536)]
        return np.concatenate(out).astype(np.float64)

    def predict_mean(self, states):
        return nets.predict_batched(self.network_.mean, np.asarray(states)).astype(np.float64)

    def uncertainty(self, states):
        """Frobenius norm of the diagonal covariance at each state, shape (N,)."""
        return frobenius_uncertainty(self.variances(states))


def frobenius_uncertainty(variances):
    """Combine per-dimension variances into one scalar: ``||diag(var)||_F = sqrt(sum var^2)``."""
    variances = np.asarray(variances, dtype=np.float64)
    return np.sqrt(np.sum(variances ** 2, axis=1))
