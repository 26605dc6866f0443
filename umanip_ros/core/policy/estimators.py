"""Behavioural-cloning policies: a plain MLP (BC) and a mixture density network (MDN).

Both learn ``action = policy(state)`` from demonstrations, curated or not, and are what the
experiments compare.  :class:`BCPolicy` regresses the mean action, so where the teacher made
inconsistent action choices it averages them (the failure the paper's curation removes);
:class:`MDNPolicy` learns a mixture of Gaussians and acts on its most probable component, the
baseline that picks one mode without curation.  Each policy carries its own state and action
normalisation and runs inference as a pure numpy forward pass with the normalisation folded into
the first and last layers, cheap enough for a 1 kHz control loop and free of torch, so a robot
node can load and run a saved policy without importing it.  Saving and loading (a directory with
``config.json`` and ``weights.safetensors``) is :mod:`umanip_ros.core.policy.io`.
"""

import math
import os

import numpy as np

from umanip_ros.core import checks
from umanip_ros.core.errors import ConfigError, DataError, UmanipError
from umanip_ros.core.policy.normalize import check_xy, Normalizer


class _Policy:
    """What both policies share: validation, normalisation, the numpy forward pass, saving."""

    kind = None
    _param_names = ()
    _label = 'policy'

    # -- scikit-learn style hyperparameters -------------------------------------------------

    def get_params(self):
        """The hyperparameters as a dict (everything ``__init__`` takes)."""
        return {name: getattr(self, name) for name in self._param_names}

    def __repr__(self):
        args = ', '.join(f'{k}={v!r}' for k, v in self.get_params().items())
        return f'{type(self).__name__}({args})'

    def _check_params(self):
        hidden = self.hidden
        if (not isinstance(hidden, (tuple, list))
                or not all(isinstance(h, (int, np.integer)) and not isinstance(h, bool) and h > 0
                           for h in hidden)):
            raise ConfigError(f'{type(self).__name__}: hidden must be a sequence of positive '
                              f'integers (layer widths), got {hidden!r}')
        owner = type(self).__name__
        for name in ('steps', 'batch_size'):
            checks.integer(getattr(self, name), name, owner=owner)
        checks.positive(self.lr, 'lr', owner=owner)
        if self.random_state is not None and not isinstance(self.random_state, (int, np.integer)):
            raise ConfigError(f'{type(self).__name__}: random_state must be an integer or None, '
                              f'got {self.random_state!r}')
        checks.non_negative(self.state_noise, 'state_noise', owner=owner)
        checks.non_negative(self.correction, 'correction', owner=owner)
        if self.progress is not None and not callable(self.progress):
            raise ConfigError(f'{type(self).__name__}: progress must be callable or None, '
                              f'got {self.progress!r}')

    # -- what each policy defines --------------------------------------------------------------

    def _n_outputs(self, n_actions):
        raise NotImplementedError

    def _loss(self):
        """The training loss of the network's output, for ``nets.train``."""
        raise NotImplementedError

    def _build_head(self, w_out, b_out):
        """Fold the action normalisation into the output layer; set the head's attributes."""
        raise NotImplementedError

    def _head(self, out):
        """Map the raw network output (single or batch) to actions."""
        raise NotImplementedError

    # -- fitting --------------------------------------------------------------------------------

    def fit(self, states, actions, state_names=None, action_names=None):
        """Learn the policy from aligned (state, action) samples.

        Parameters
        ----------
        states : (N, ds) array_like
        actions : (N, da) array_like
        state_names, action_names : sequence of str, optional
            Column names, saved with the policy (e.g. ``('x', 'y')`` and ``('vx', 'vy')``).

        Returns
        -------
        self
        """
        # torch is needed to train only; importing it here keeps loading and running a saved
        # policy torch-free: a control node starts faster and needs no torch.
        import torch

        from umanip_ros.core.policy import nets

        self._check_params()
        states, actions, _ = check_xy(states, actions)
        self.state_names_ = check_names(state_names, states.shape[1], 'state_names')
        self.action_names_ = check_names(action_names, actions.shape[1], 'action_names')
        self.n_features_in_ = states.shape[1]
        self.n_actions_ = actions.shape[1]
        self.state_normalizer_ = Normalizer.fit_range(states)
        self.action_normalizer_ = Normalizer.fit_maxabs(actions)

        generator = nets.seed_everything(self.random_state)
        model = nets.mlp(self.n_features_in_, self._n_outputs(self.n_actions_),
                         hidden=tuple(int(h) for h in self.hidden))
        tensors = (nets.to_tensor(self.state_normalizer_.transform(states)),
                   nets.to_tensor(self.action_normalizer_.transform(actions)))
        steps = nets.step_budget(len(states), int(self.batch_size), int(self.steps))
        self.train_loss_ = nets.train(model, self._loss(), tensors, steps,
                                      batch_size=int(self.batch_size), lr=float(self.lr),
                                      generator=generator, progress=self.progress,
                                      label=self._label, augment=self._noise(generator))
        model.eval()
        self.model_ = model
        with torch.no_grad():
            weights = {k: v.detach().cpu().numpy().copy() for k, v in model.state_dict().items()}
        self._set_weights(weights)
        return self

    def _noise(self, generator):
        """What ``nets.train`` does to each minibatch, or None: noise on the input states.

        The policy also sees states a little off the demonstrated paths and learns to act there
        like the teacher nearby.  With ``correction`` it also learns to come back: a state moved
        by d (a position) gets the teacher's action minus correction * d on that position's
        velocity, so a rollout that drifted sideways is pulled back onto the demonstrated path
        instead of carrying its offset into the next turn.  A velocity policy without it has
        nothing that corrects a drift.
        """
        if not self.state_noise > 0:
            return None
        import torch

        from umanip_ros.core.policy import nets
        noise = float(self.state_noise)
        pull = nets.to_tensor(self._pull_matrix())

        def augment(s, a):
            d = noise * torch.randn(s.shape, generator=generator)
            return s + d, a - d @ pull
        return augment

    def _pull_matrix(self):
        """(ds, da), normalised units: the correction of each action for a unit state offset.

        Only a position and its own velocity pair up (``x`` with ``vx``, by the field names);
        without names, or for any other column, nothing is corrected.
        """
        pull = np.zeros((self.n_features_in_, self.n_actions_))
        names_s, names_a = self.state_names_ or (), self.action_names_ or ()
        for i, name in enumerate(names_s):
            if 'v' + name in names_a:
                j = names_a.index('v' + name)
                pull[i, j] = (self.correction * self.state_normalizer_.scale[i]
                              / self.action_normalizer_.scale[j])
        return pull

    # -- the numpy forward pass ---------------------------------------------------------------

    def _set_weights(self, weights):
        """Keep the trained float32 weights and derive the folded float64 inference layers."""
        self.weights_ = weights
        n_layers = len(self.hidden) + 1
        ws = [np.asarray(weights[f'{2 * i}.weight'], dtype=np.float64) for i in range(n_layers)]
        bs = [np.asarray(weights[f'{2 * i}.bias'], dtype=np.float64) for i in range(n_layers)]
        # z = (s - c) / k, so W z + b = (W / k) s + (b - W (c / k)): the state normalisation
        # costs nothing per call.  Weights are stored (in, out) so one ``x @ W`` serves a single
        # state (ds,) and a batch (N, ds) alike.
        c, k = self.state_normalizer_.center, self.state_normalizer_.scale
        ws[0], bs[0] = ws[0] / k, bs[0] - ws[0] @ (c / k)
        self._hidden_layers = [(np.ascontiguousarray(w.T), np.ascontiguousarray(b))
                               for w, b in zip(ws[:-1], bs[:-1])]
        self._build_head(ws[-1], bs[-1])

    def _check_fitted(self):
        if not hasattr(self, 'weights_'):
            raise UmanipError(f'{type(self).__name__} is not fitted: call fit() or load a saved '
                              f'policy first')

    def _features(self, states):
        """Validate ``states`` and return them with the last hidden layer's activations."""
        self._check_fitted()
        x = np.asarray(states, dtype=np.float64)
        if x.shape[-1:] != (self.n_features_in_,) or x.ndim > 2:
            raise DataError(f'states must have shape ({self.n_features_in_},) or '
                            f'(N, {self.n_features_in_}), got {x.shape}')
        # A NaN state would become a NaN velocity command; refuse it here instead.
        if not np.isfinite(x).all():
            raise DataError('states holds NaN or inf')
        h = x
        for w, b in self._hidden_layers:
            # np.dot rather than @: less call overhead for a single state.
            h = np.tanh(np.dot(h, w) + b)
        return h

    def predict(self, states):
        """The action for one state ``(ds,) -> (da,)`` or for many ``(N, ds) -> (N, da)``.

        Pure numpy, float64, no torch; thread-safe (no shared buffers).
        """
        return self._head(self._features(states))

    # -- saving and loading -------------------------------------------------------------------

    def _weight_shapes(self):
        widths = [self.n_features_in_, *(int(h) for h in self.hidden),
                  self._n_outputs(self.n_actions_)]
        shapes = {}
        for i, (n_in, n_out) in enumerate(zip(widths[:-1], widths[1:])):
            shapes[f'{2 * i}.weight'] = (n_out, n_in)
            shapes[f'{2 * i}.bias'] = (n_out,)
        return shapes

    def save(self, path):
        """Write the policy to the directory ``path`` (see :func:`io.save_policy`)."""
        from umanip_ros.core.policy import io
        return io.save_policy(self, path)

    @classmethod
    def load(cls, path):
        """Read a policy saved by :meth:`save`; it must be of this class' kind."""
        from umanip_ros.core.policy import io
        policy = io.load_policy(path)
        if not isinstance(policy, cls):
            raise ConfigError(f'{os.path.join(os.fspath(path), io.CONFIG_FILE)}: kind is '
                              f'{policy.kind!r}, expected {cls.kind!r}')
        return policy


class BCPolicy(_Policy):
    """Behavioural cloning: an MLP regressing the action, trained with MSE on normalised data.

    Parameters
    ----------
    hidden : tuple of int
        Hidden layer widths (tanh activations).
    steps : int
        Adam minibatch steps at most (``nets.step_budget``: fewer on a small data set).
    batch_size : int
    lr : float
        Initial learning rate (cosine-annealed).
    random_state : int or None
        Seeds the initialisation and the minibatch draws.
    progress : callable, optional
        ``progress(label, step, steps, loss, eta_s)``, passed on to :func:`nets.train`.
    state_noise : float
        Standard deviation of the Gaussian noise added to the normalised input states during
        training (states span [-1, 1]); 0 turns it off.
    correction : float
        Gain (1/s) of the pull back onto the demonstrated path learned from the noisy states:
        a position off by d gets its velocity label changed by ``-correction * d``.  It pairs
        a state column with an action column by name (``x`` with ``vx``), so it needs
        ``state_names`` and ``action_names``; 0 turns it off.

    Attributes
    ----------
    n_features_in_, n_actions_ : int
        State and action dimensions.
    state_normalizer_, action_normalizer_ : Normalizer
        Range normalisation of states, max-abs normalisation of actions.
    state_names_, action_names_ : tuple of str or None
    train_loss_ : float
        Mean loss over the last tenth of training (normalised units).
    weights_ : dict of str to ndarray
        The trained float32 weights, as saved.
    model_ : torch.nn.Sequential
        The trained network (after :meth:`fit` only; a loaded policy runs without torch).
    """

    kind = 'bc'
    _param_names = ('hidden', 'steps', 'batch_size', 'lr', 'random_state', 'progress',
                    'state_noise', 'correction')
    _label = 'BC policy'

    def __init__(self, hidden=(64, 64), steps=1000, batch_size=256, lr=0.01, random_state=0,
                 progress=None, state_noise=0.05, correction=1.0):
        self.state_noise = state_noise
        self.correction = correction
        self.hidden = hidden
        self.steps = steps
        self.batch_size = batch_size
        self.lr = lr
        self.random_state = random_state
        self.progress = progress

    def _n_outputs(self, n_actions):
        return n_actions

    def _loss(self):
        from umanip_ros.core.policy import nets
        return nets.MSE()

    def _build_head(self, w_out, b_out):
        # a = k z + c with z = W h + b: fold the action scale into the output layer.
        c, k = self.action_normalizer_.center, self.action_normalizer_.scale
        self._w_out = np.ascontiguousarray((w_out * k[:, None]).T)
        self._b_out = np.ascontiguousarray(b_out * k + c)

    def _head(self, h):
        return np.dot(h, self._w_out) + self._b_out


class MDNPolicy(_Policy):
    """A mixture density network policy that acts on its most probable component.

    The network outputs, per state, the logits of ``n_components`` mixture weights and the means
    and scales of diagonal Gaussian components; training minimises the mixture's negative log
    likelihood (log-sum-exp over components).  :meth:`predict` returns the mean of the component
    with the largest mixture weight at that state, so two inconsistent action choices give one
    of them, not their average.

    Parameters
    ----------
    n_components : int
        Number of Gaussian components.
    min_scale : float
        Floor on each component's standard deviation in normalised action units (softplus plus
        this floor): teleoperation holds a velocity constant for long stretches, and without a
        floor the likelihood would reward collapsing a component onto those repeated values.
    hidden, steps, batch_size, lr, random_state, progress, state_noise, correction
        As for :class:`BCPolicy`.

    Attributes
    ----------
    As for :class:`BCPolicy`.
    """

    kind = 'mdn'
    _param_names = ('n_components', 'hidden', 'steps', 'batch_size', 'lr', 'random_state',
                    'progress', 'min_scale', 'state_noise', 'correction')
    _label = 'MDN policy'

    def __init__(self, n_components=5, hidden=(64, 64), steps=3000, batch_size=256, lr=3e-3,
                 random_state=0, progress=None, min_scale=1e-2, state_noise=0.03,
                 correction=1.0):
        self.state_noise = state_noise
        self.correction = correction
        self.n_components = n_components
        self.hidden = hidden
        self.steps = steps
        self.batch_size = batch_size
        self.lr = lr
        self.random_state = random_state
        self.progress = progress
        self.min_scale = min_scale

    def _check_params(self):
        super()._check_params()
        checks.integer(self.n_components, 'n_components', owner='MDNPolicy')
        checks.positive(self.min_scale, 'min_scale', owner='MDNPolicy')

    def _n_outputs(self, n_actions):
        # Logits, then the component means, then the raw scales, component-major.
        return int(self.n_components) * (1 + 2 * n_actions)

    def _loss(self):
        import torch
        from torch.nn import functional

        n_k, min_scale = int(self.n_components), float(self.min_scale)
        log_2pi = math.log(2.0 * math.pi)

        def loss(out, a):
            d = a.shape[1]
            logits, mu, raw = torch.split(out, [n_k, n_k * d, n_k * d], dim=1)
            mu = mu.reshape(-1, n_k, d)
            sigma = functional.softplus(raw).reshape(-1, n_k, d) + min_scale
            z = (a.unsqueeze(1) - mu) / sigma
            log_normal = (-0.5 * z * z - torch.log(sigma)).sum(dim=2) - 0.5 * d * log_2pi
            log_joint = functional.log_softmax(logits, dim=1) + log_normal
            return -torch.logsumexp(log_joint, dim=1).mean()
        return loss

    def _build_head(self, w_out, b_out):
        n_k, d = int(self.n_components), self.n_actions_
        c, k = self.action_normalizer_.center, self.action_normalizer_.scale
        w_logit, w_mu, w_raw = np.split(w_out, [n_k, n_k * (1 + d)])
        b_logit, b_mu, b_raw = np.split(b_out, [n_k, n_k * (1 + d)])
        k_rep, c_rep = np.tile(k, n_k), np.tile(c, n_k)
        # predict needs only the logits and the means: the scale rows are left out of its head.
        self._w_out = np.ascontiguousarray(
            np.concatenate([w_logit, w_mu * k_rep[:, None]]).T)
        self._b_out = np.ascontiguousarray(np.concatenate([b_logit, b_mu * k_rep + c_rep]))
        self._w_raw = np.ascontiguousarray(w_raw.T)
        self._b_raw = np.ascontiguousarray(b_raw)
        self._scale_rep = k_rep
        self._n_k = n_k

    def _head(self, h):
        n_k, d = self._n_k, self.n_actions_
        out = np.dot(h, self._w_out) + self._b_out
        if out.ndim == 1:
            j = n_k + d * int(out[:n_k].argmax())
            return out[j:j + d].copy()
        best = np.argmax(out[:, :n_k], axis=1)
        means = out[:, n_k:].reshape(len(out), n_k, d)
        return means[np.arange(len(out)), best]

    def mixture(self, states):
        """The mixture at each state, in action units.

        Returns
        -------
        weights : (N, K) or (K,)
        means, scales : (N, K, da) or (K, da)
        """
        h = self._features(states)
        n_k, d = self._n_k, self.n_actions_
        out = np.dot(h, self._w_out) + self._b_out
        logits = out[..., :n_k]
        weights = np.exp(logits - logits.max(axis=-1, keepdims=True))
        weights /= weights.sum(axis=-1, keepdims=True)
        means = out[..., n_k:].reshape(*out.shape[:-1], n_k, d)
        raw = np.dot(h, self._w_raw) + self._b_raw
        # Softplus as torch computes it, log1p(exp(x)) without overflow.
        sigma = np.logaddexp(0.0, raw) + float(self.min_scale)
        scales = (sigma * self._scale_rep).reshape(*out.shape[:-1], n_k, d)
        return weights, means, scales


def check_names(names, n, what):
    if names is None:
        return None
    sequence = isinstance(names, (list, tuple, np.ndarray))
    if not sequence or not all(isinstance(s, str) for s in names):
        raise DataError(f'{what} must be a sequence of strings, got {names!r}')
    names = tuple(names)
    if len(names) != n:
        raise DataError(f'{what} has {len(names)} names but the data has {n} columns')
    return names
