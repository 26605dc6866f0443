"""Behavioural-cloning policies: a plain MLP (BC) and a mixture density network (MDN).

Both learn ``action = policy(state)`` from demonstrations, curated or not, and are what the
experiments compare.  :class:`BCPolicy` regresses the mean action, so where the teacher made
inconsistent action choices it averages them (the failure the paper's curation removes);
:class:`MDNPolicy` learns a mixture of Gaussians and acts on its most probable component, the
baseline that picks one mode without curation.  Each policy carries its own state and action
normalisation and runs inference as a pure numpy forward pass with the normalisation folded into
the first and last layers, cheap enough for a 1 kHz control loop and free of torch, so a robot
node can load and run a saved policy without importing it.  A policy is saved as a directory with
``config.json`` and ``weights.safetensors``; loading never executes code.
"""

import json
import math
import os

import numpy as np
from safetensors import SafetensorError
from safetensors.numpy import load_file, save_file

from umanip_ros.core.errors import ConfigError, DataError, UmanipError
from umanip_ros.core.normalize import check_xy, Normalizer

FORMAT_VERSION = 1
CONFIG_FILE = 'config.json'
WEIGHTS_FILE = 'weights.safetensors'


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
        for name in ('steps', 'batch_size'):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
                raise ConfigError(f'{type(self).__name__}: {name} must be a positive integer, '
                                  f'got {value!r}')
        if not (isinstance(self.lr, (int, float)) and math.isfinite(self.lr) and self.lr > 0):
            raise ConfigError(f'{type(self).__name__}: lr must be a positive number, '
                              f'got {self.lr!r}')
        if self.random_state is not None and not isinstance(self.random_state, (int, np.integer)):
            raise ConfigError(f'{type(self).__name__}: random_state must be an integer or None, '
                              f'got {self.random_state!r}')
        noise = self.state_noise
        if not (isinstance(noise, (int, float)) and math.isfinite(noise) and noise >= 0):
            raise ConfigError(f'{type(self).__name__}: state_noise must be a number >= 0, '
                              f'got {noise!r}')
        if self.progress is not None and not callable(self.progress):
            raise ConfigError(f'{type(self).__name__}: progress must be callable or None, '
                              f'got {self.progress!r}')

    # -- what each policy defines --------------------------------------------------------------

    def _n_outputs(self, n_actions):
        raise NotImplementedError

    def _loss_fn(self, model):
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
        # policy torch-free (about a second less start-up for a control node, no torch needed).
        import torch

        from umanip_ros.core import nets

        self._check_params()
        states, actions, _ = check_xy(states, actions)
        self.state_names_ = _check_names(state_names, states.shape[1], 'state_names')
        self.action_names_ = _check_names(action_names, actions.shape[1], 'action_names')
        self.n_features_in_ = states.shape[1]
        self.n_actions_ = actions.shape[1]
        self.state_normalizer_ = Normalizer.fit_range(states)
        self.action_normalizer_ = Normalizer.fit_maxabs(actions)

        generator = nets.seed_everything(self.random_state)
        model = nets.mlp(self.n_features_in_, self._n_outputs(self.n_actions_),
                         hidden=tuple(int(h) for h in self.hidden))
        tensors = (nets.to_tensor(self.state_normalizer_.transform(states)),
                   nets.to_tensor(self.action_normalizer_.transform(actions)))
        # These networks are too small for intra-op parallelism to pay; with a second thread,
        # torch spin-waits for a core, and on a busy 2-core machine a 3 s fit took over 60 s.
        loss_fn = self._loss_fn(model)
        if self.state_noise > 0:
            # Noise on the input states (not on the actions): the policy also sees states a
            # little off the demonstrated paths and learns to keep acting there like the
            # teacher nearby, instead of extrapolating once a rollout drifts off the data.
            clean_loss, noise = loss_fn, float(self.state_noise)

            def loss_fn(s, a):
                return clean_loss(s + noise * torch.randn(s.shape, generator=generator), a)
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            self.train_loss_ = nets.train(model.parameters(), loss_fn, tensors,
                                          int(self.steps), batch_size=int(self.batch_size),
                                          lr=float(self.lr), generator=generator,
                                          progress=self.progress, label=self._label)
        finally:
            torch.set_num_threads(threads)
        model.eval()
        self.model_ = model
        with torch.no_grad():
            weights = {k: v.detach().cpu().numpy().copy() for k, v in model.state_dict().items()}
        self._set_weights(weights)
        return self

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
            # np.dot rather than @: for one state it costs about a third less.
            h = np.tanh(np.dot(h, w) + b)
        return h

    def predict(self, states):
        """The action for one state ``(ds,) -> (da,)`` or for many ``(N, ds) -> (N, da)``.

        Pure numpy, float64, no torch; thread-safe (no shared buffers).
        """
        return self._head(self._features(states))

    # -- saving and loading -------------------------------------------------------------------

    def _config(self):
        params = self.get_params()
        params.pop('progress')
        params['hidden'] = [int(h) for h in params['hidden']]
        return {
            'format_version': FORMAT_VERSION,
            'kind': self.kind,
            'hyperparameters': params,
            'n_states': int(self.n_features_in_),
            'n_actions': int(self.n_actions_),
            'state_names': None if self.state_names_ is None else list(self.state_names_),
            'action_names': None if self.action_names_ is None else list(self.action_names_),
            'state_normalizer': self.state_normalizer_.to_dict(),
            'action_normalizer': self.action_normalizer_.to_dict(),
            'train_loss': float(self.train_loss_),
        }

    def _weight_shapes(self):
        widths = [self.n_features_in_, *(int(h) for h in self.hidden),
                  self._n_outputs(self.n_actions_)]
        shapes = {}
        for i, (n_in, n_out) in enumerate(zip(widths[:-1], widths[1:])):
            shapes[f'{2 * i}.weight'] = (n_out, n_in)
            shapes[f'{2 * i}.bias'] = (n_out,)
        return shapes

    def save(self, path):
        """Write the policy to the directory ``path`` (created, parents too; files overwritten).

        Returns
        -------
        str
            ``path``.
        """
        self._check_fitted()
        path = os.fspath(path)
        try:
            os.makedirs(path, exist_ok=True)
            # Each file is written beside its final name and renamed, so an interrupted save
            # never leaves a half-written file in place of a good one.
            weights_tmp = os.path.join(path, WEIGHTS_FILE + '.tmp')
            save_file({k: np.ascontiguousarray(v) for k, v in self.weights_.items()},
                      weights_tmp, metadata={'kind': self.kind,
                                             'format_version': str(FORMAT_VERSION)})
            os.replace(weights_tmp, os.path.join(path, WEIGHTS_FILE))
            config_tmp = os.path.join(path, CONFIG_FILE + '.tmp')
            with open(config_tmp, 'w', encoding='utf-8') as f:
                # numpy scalars (e.g. random_state=np.int64(3)) are written as plain numbers.
                json.dump(self._config(), f, indent=2, default=lambda v: v.item())
                f.write('\n')
            os.replace(config_tmp, os.path.join(path, CONFIG_FILE))
        except OSError as e:
            raise ConfigError(f'cannot save policy to {path}: {e}') from e
        return path

    @classmethod
    def load(cls, path):
        """Read a policy saved by :meth:`save`; it must be of this class' kind."""
        policy = load_policy(path)
        if not isinstance(policy, cls):
            raise ConfigError(f'{os.path.join(os.fspath(path), CONFIG_FILE)}: kind is '
                              f'{policy.kind!r}, expected {cls.kind!r}')
        return policy


class BCPolicy(_Policy):
    """Behavioural cloning: an MLP regressing the action, trained with MSE on normalised data.

    Parameters
    ----------
    hidden : tuple of int
        Hidden layer widths (tanh activations).
    steps : int
        Adam minibatch steps (a fixed budget, whatever the number of samples).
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
                    'state_noise')
    _label = 'BC policy'

    def __init__(self, hidden=(64, 64), steps=3000, batch_size=256, lr=3e-3, random_state=0,
                 progress=None, state_noise=0.03):
        self.state_noise = state_noise
        self.hidden = hidden
        self.steps = steps
        self.batch_size = batch_size
        self.lr = lr
        self.random_state = random_state
        self.progress = progress

    def _n_outputs(self, n_actions):
        return n_actions

    def _loss_fn(self, model):
        def loss(s, a):
            return ((model(s) - a) ** 2).mean()
        return loss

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
    hidden, steps, batch_size, lr, random_state, progress
        As for :class:`BCPolicy`.

    Attributes
    ----------
    As for :class:`BCPolicy`.
    """

    kind = 'mdn'
    _param_names = ('n_components', 'hidden', 'steps', 'batch_size', 'lr', 'random_state',
                    'progress', 'min_scale', 'state_noise')
    _label = 'MDN policy'

    def __init__(self, n_components=5, hidden=(64, 64), steps=3000, batch_size=256, lr=3e-3,
                 random_state=0, progress=None, min_scale=1e-2, state_noise=0.03):
        self.state_noise = state_noise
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
        k = self.n_components
        if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or k < 1:
            raise ConfigError(f'MDNPolicy: n_components must be a positive integer, got {k!r}')
        s = self.min_scale
        if not (isinstance(s, (int, float)) and math.isfinite(s) and s > 0):
            raise ConfigError(f'MDNPolicy: min_scale must be a positive number, got {s!r}')

    def _n_outputs(self, n_actions):
        # Logits, then the component means, then the raw scales, component-major.
        return int(self.n_components) * (1 + 2 * n_actions)

    def _loss_fn(self, model):
        import torch
        from torch.nn import functional

        n_k, min_scale = int(self.n_components), float(self.min_scale)
        log_2pi = math.log(2.0 * math.pi)

        def loss(s, a):
            out = model(s)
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


_KINDS = {cls.kind: cls for cls in (BCPolicy, MDNPolicy)}


def load_policy(path):
    """Read a policy directory written by ``save`` and return a :class:`BCPolicy` or
    :class:`MDNPolicy`, ready to ``predict``.

    Raises
    ------
    ConfigError
        The directory, its ``config.json`` or its ``weights.safetensors`` is missing, unreadable
        or inconsistent; the message names the path and what was wrong.
    """
    path = os.fspath(path)
    config_path = os.path.join(path, CONFIG_FILE)
    weights_path = os.path.join(path, WEIGHTS_FILE)
    if not os.path.isdir(path):
        raise ConfigError(f'{path}: no such policy directory (expected a directory with '
                          f'{CONFIG_FILE} and {WEIGHTS_FILE})')
    try:
        with open(config_path, encoding='utf-8') as f:
            config = json.load(f)
    except FileNotFoundError as e:
        raise ConfigError(f'{config_path}: missing, not a saved policy directory') from e
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ConfigError(f'{config_path}: cannot read it as JSON: {e}') from e
    policy = _policy_from_config(config, config_path)

    try:
        weights = load_file(weights_path)
    except FileNotFoundError as e:
        raise ConfigError(f'{weights_path}: missing') from e
    except (OSError, SafetensorError) as e:
        raise ConfigError(f'{weights_path}: not a readable safetensors file: {e}') from e
    expected = policy._weight_shapes()
    if set(weights) != set(expected):
        raise ConfigError(f'{weights_path}: tensors {sorted(weights)} do not match the network '
                          f'in {config_path}, which needs {sorted(expected)}')
    for name, shape in expected.items():
        w = weights[name]
        if w.shape != shape:
            raise ConfigError(f'{weights_path}: tensor {name!r} has shape {w.shape}, but '
                              f'{config_path} needs {shape}')
        if not np.issubdtype(w.dtype, np.floating) or not np.all(np.isfinite(w)):
            raise ConfigError(f'{weights_path}: tensor {name!r} must hold finite floats')
    policy._set_weights(weights)
    return policy


def _policy_from_config(config, config_path):
    """Build an unfitted-but-configured policy from a parsed config.json, checking every field."""
    def bad(what):
        return ConfigError(f'{config_path}: {what}')

    if not isinstance(config, dict):
        raise bad(f'expected a JSON object, got {type(config).__name__}')
    version = config.get('format_version')
    if version != FORMAT_VERSION:
        raise bad(f'format_version is {version!r}, this version of umanip_ros reads '
                  f'{FORMAT_VERSION}')
    kind = config.get('kind')
    if kind not in _KINDS:
        raise bad(f'unknown kind {kind!r}, expected one of {sorted(_KINDS)}')
    cls = _KINDS[kind]
    params = config.get('hyperparameters')
    if not isinstance(params, dict):
        raise bad('hyperparameters must be a JSON object')
    # progress is a callable of the session that trained, never saved.
    saved = set(cls._param_names) - {'progress'}
    if set(params) != saved:
        raise bad(f'hyperparameters for kind {kind!r} must be exactly {sorted(saved)}, got '
                  f'{sorted(params)}')
    if isinstance(params.get('hidden'), list):
        params = dict(params, hidden=tuple(params['hidden']))
    policy = cls(**params)
    try:
        policy._check_params()
    except ConfigError as e:
        raise bad(str(e)) from e

    for key in ('n_states', 'n_actions'):
        n = config.get(key)
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise bad(f'{key} must be a positive integer, got {n!r}')
    policy.n_features_in_ = config['n_states']
    policy.n_actions_ = config['n_actions']
    for key, n in (('state_names', policy.n_features_in_), ('action_names', policy.n_actions_)):
        try:
            setattr(policy, key + '_', _check_names(config.get(key), n, key))
        except DataError as e:
            raise bad(str(e)) from e
    policy.state_normalizer_ = _normalizer(config.get('state_normalizer'),
                                           policy.n_features_in_, 'state_normalizer', bad)
    policy.action_normalizer_ = _normalizer(config.get('action_normalizer'),
                                            policy.n_actions_, 'action_normalizer', bad)
    loss = config.get('train_loss', float('nan'))
    if not isinstance(loss, (int, float)) or isinstance(loss, bool):
        raise bad(f'train_loss must be a number, got {loss!r}')
    policy.train_loss_ = float(loss)
    return policy


def _normalizer(d, n, key, bad):
    if not isinstance(d, dict) or set(d) != {'center', 'scale'}:
        raise bad(f'{key} must be an object with "center" and "scale"')
    try:
        norm = Normalizer.from_dict(d)
    except (TypeError, ValueError) as e:
        raise bad(f'{key} must hold lists of numbers: {e}') from e
    for name, arr in (('center', norm.center), ('scale', norm.scale)):
        if arr.shape != (n,) or not np.all(np.isfinite(arr)):
            raise bad(f'{key}.{name} must be {n} finite numbers, got {d[name]!r}')
    if not np.all(norm.scale > 0):
        raise bad(f'{key}.scale must be positive, got {d["scale"]!r}')
    return norm


def _check_names(names, n, what):
    if names is None:
        return None
    if isinstance(names, str) or not all(isinstance(s, str) for s in names):
        raise DataError(f'{what} must be a sequence of strings, got {names!r}')
    names = tuple(names)
    if len(names) != n:
        raise DataError(f'{what} has {len(names)} names but the data has {n} columns')
    return names
