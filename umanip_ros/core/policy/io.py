"""Saving and loading policies: ``config.json`` plus ``weights.safetensors``, no pickle.

A saved policy is a directory with its configuration (kind, hyperparameters, shapes, names and
normalisers, as JSON) and its trained float32 weights (safetensors); loading checks every field
against the network it describes and never executes code.
"""

import json
import os

import numpy as np
from safetensors import safe_open, SafetensorError
from safetensors.numpy import save_file

from umanip_ros.core import checks
from umanip_ros.core.errors import ConfigError, DataError
from umanip_ros.core.files import read_json
from umanip_ros.core.policy.estimators import BCPolicy, check_names, MDNPolicy
from umanip_ros.core.policy.normalize import Normalizer

FORMAT_VERSION = 2
#: Format 1 had no ``correction`` hyperparameter (such policies were trained without it); it
#: only matters for training, so format 1 files still load.
READ_VERSIONS = (1, 2)
CONFIG_FILE = 'config.json'
WEIGHTS_FILE = 'weights.safetensors'
#: Largest ``config.json`` read, bytes.  A saved policy's is a few kB (its normalisers hold a few
#: numbers per state and action dimension); anything far larger is not one.
MAX_CONFIG_BYTES = 1 << 20
#: Largest safetensors header read, bytes (the library itself allows 100 MB).  It lists one
#: entry of about 100 bytes per tensor, and a policy has two per layer.
MAX_HEADER_BYTES = 1 << 20


def policy_config(policy):
    """What ``config.json`` holds: the kind, the hyperparameters, the shapes, the normalisers."""
    params = policy.get_params()
    params.pop('progress')
    params['hidden'] = [int(h) for h in params['hidden']]
    return {
        'format_version': FORMAT_VERSION,
        'kind': policy.kind,
        'hyperparameters': params,
        'n_states': int(policy.n_features_in_),
        'n_actions': int(policy.n_actions_),
        'state_names': None if policy.state_names_ is None else list(policy.state_names_),
        'action_names': None if policy.action_names_ is None else list(policy.action_names_),
        'state_normalizer': policy.state_normalizer_.to_dict(),
        'action_normalizer': policy.action_normalizer_.to_dict(),
        'train_loss': float(policy.train_loss_),
    }


def save_policy(policy, path):
    """Write the policy to the directory ``path`` (created, parents too; files overwritten).

    Returns
    -------
    str
        ``path``.
    """
    policy._check_fitted()
    path = os.fspath(path)
    try:
        os.makedirs(path, exist_ok=True)
        # Each file is written beside its final name and renamed, so an interrupted save
        # never leaves a half-written file in place of a good one.
        weights_tmp = os.path.join(path, WEIGHTS_FILE + '.tmp')
        save_file({k: np.ascontiguousarray(v) for k, v in policy.weights_.items()},
                  weights_tmp, metadata={'kind': policy.kind,
                                         'format_version': str(FORMAT_VERSION)})
        os.replace(weights_tmp, os.path.join(path, WEIGHTS_FILE))
        config_tmp = os.path.join(path, CONFIG_FILE + '.tmp')
        with open(config_tmp, 'w', encoding='utf-8') as f:
            # numpy scalars (e.g. random_state=np.int64(3)) are written as plain numbers.
            json.dump(policy_config(policy), f, indent=2, default=lambda v: v.item())
            f.write('\n')
        os.replace(config_tmp, os.path.join(path, CONFIG_FILE))
    except OSError as e:
        raise ConfigError(f'cannot save policy to {path}: {e}') from e
    return path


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
        config = read_json(config_path, MAX_CONFIG_BYTES)
    except FileNotFoundError as e:
        raise ConfigError(f'{config_path}: missing, not a saved policy directory') from e
    policy = _policy_from_config(config, config_path)
    policy._set_weights(_read_weights(weights_path, policy._weight_shapes(), config_path))
    return policy


def _read_weights(weights_path, expected, config_path):
    """The tensors of ``weights_path``, checked against ``expected`` ({name: shape}) before any
    is read: the header's size first, then the names and shapes it lists."""
    try:
        with open(weights_path, 'rb') as f:
            head = f.read(8)
    except FileNotFoundError as e:
        raise ConfigError(f'{weights_path}: missing') from e
    except OSError as e:
        raise ConfigError(f'{weights_path}: not a readable safetensors file: {e}') from e
    # The format: an unsigned 64-bit little-endian header length, then the JSON header.
    if len(head) == 8 and int.from_bytes(head, 'little') > MAX_HEADER_BYTES:
        raise ConfigError(f'{weights_path}: not the weights of a policy: its header claims '
                          f'{int.from_bytes(head, "little")} bytes, more than '
                          f'{MAX_HEADER_BYTES}')
    try:
        with safe_open(weights_path, framework='np') as f:
            shapes = {name: tuple(f.get_slice(name).get_shape()) for name in f.keys()}
            if set(shapes) != set(expected):
                raise ConfigError(f'{weights_path}: tensors {sorted(shapes)} do not match the '
                                  f'network in {config_path}, which needs {sorted(expected)}')
            for name, shape in expected.items():
                if shapes[name] != shape:
                    raise ConfigError(f'{weights_path}: tensor {name!r} has shape '
                                      f'{shapes[name]}, but {config_path} needs {shape}')
            weights = {name: f.get_tensor(name) for name in expected}
    except (OSError, SafetensorError) as e:
        raise ConfigError(f'{weights_path}: not a readable safetensors file: {e}') from e
    for name, w in weights.items():
        if not np.issubdtype(w.dtype, np.floating) or not np.all(np.isfinite(w)):
            raise ConfigError(f'{weights_path}: tensor {name!r} must hold finite floats')
    return weights


def _policy_from_config(config, config_path):
    """Build an unfitted-but-configured policy from a parsed config.json, checking every field."""
    def bad(what):
        return ConfigError(f'{config_path}: {what}')

    if not isinstance(config, dict):
        raise bad(f'expected a JSON object, got {type(config).__name__}')
    version = config.get('format_version')
    if isinstance(version, bool) or version not in READ_VERSIONS:
        raise bad(f'format_version is {version!r}, this version of umanip_ros reads '
                  f'{list(READ_VERSIONS)}')
    kind = config.get('kind')
    kinds = {cls.kind: cls for cls in (BCPolicy, MDNPolicy)}
    if not isinstance(kind, str) or kind not in kinds:
        raise bad(f'unknown kind {kind!r}, expected one of {sorted(kinds)}')
    cls = kinds[kind]
    params = config.get('hyperparameters')
    if not isinstance(params, dict):
        raise bad('hyperparameters must be a JSON object')
    # progress is a callable of the session that trained, never saved.
    saved = set(cls._param_names) - {'progress'} - ({'correction'} if version == 1 else set())
    if set(params) != saved:
        raise bad(f'hyperparameters for kind {kind!r} must be exactly {sorted(saved)}, got '
                  f'{sorted(params)}')
    if isinstance(params.get('hidden'), list):
        params = dict(params, hidden=tuple(params['hidden']))
    policy = cls(**({'correction': 0.0} if version == 1 else {}), **params)
    try:
        policy._check_params()
    except ConfigError as e:
        raise bad(str(e)) from e

    for key in ('n_states', 'n_actions'):
        try:
            checks.integer(config.get(key), key)
        except ConfigError as e:
            raise bad(str(e)) from e
    policy.n_features_in_ = config['n_states']
    policy.n_actions_ = config['n_actions']
    for key, n in (('state_names', policy.n_features_in_), ('action_names', policy.n_actions_)):
        try:
            setattr(policy, key + '_', check_names(config.get(key), n, key))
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
