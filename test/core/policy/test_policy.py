"""Tests of the behavioural-cloning policies (umanip_ros.core.policy): what they learn, the numpy
inference path against torch, normalisation, saving and every way a saved policy can be bad."""

import json
import os
import subprocess
import sys
import threading

import numpy as np
import pytest
import torch

from umanip_ros.core.errors import ConfigError, DataError, UmanipError
from umanip_ros.core.policy import BCPolicy, load_policy, MDNPolicy

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
THETA = 0.7
ROTATION = np.array([[np.cos(THETA), -np.sin(THETA)], [np.sin(THETA), np.cos(THETA)]])


def rotation_data(n, seed):
    """States in [-1, 1]^2, actions their rotation by THETA: a smooth known answer."""
    states = np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 2))
    return states, states @ ROTATION.T


def bimodal_data(n, seed):
    """vx = -0.5 everywhere; for x > 0 the teacher goes vy = +1 or -1 (50/50), else vy = 0."""
    rng = np.random.default_rng(seed)
    states = rng.uniform(-1.0, 1.0, (n, 2))
    vy = np.where(states[:, 0] > 0, rng.choice([-1.0, 1.0], n), 0.0)
    return states, np.column_stack([np.full(n, -0.5), vy])


def torch_actions(policy, states):
    """What the trained torch network says, normalisation applied by hand."""
    z = policy.state_normalizer_.transform(np.atleast_2d(states))
    with torch.no_grad():
        out = policy.model_(torch.as_tensor(z, dtype=torch.float32)).double().numpy()
    if isinstance(policy, MDNPolicy):
        k, d = policy.n_components, policy.n_actions_
        best = out[:, :k].argmax(axis=1)
        out = out[:, k:k + k * d].reshape(-1, k, d)[np.arange(len(out)), best]
    return policy.action_normalizer_.inverse(out)


@pytest.fixture(scope='module')
def bc_rotation():
    states, actions = rotation_data(2000, seed=0)
    # No state noise: this measures how exactly the network fits and the numpy pass matches.
    return BCPolicy(steps=1500, random_state=0, state_noise=0.0).fit(
        states, actions, state_names=('x', 'y'), action_names=('vx', 'vy'))


@pytest.fixture(scope='module')
def bimodal_policies():
    states, actions = bimodal_data(2000, seed=1)
    mdn = MDNPolicy(n_components=5, steps=1500, random_state=0).fit(states, actions)
    bc = BCPolicy(steps=1500, random_state=0).fit(states, actions)
    return mdn, bc


@pytest.fixture(scope='module')
def saved_tiny(tmp_path_factory):
    """A barely trained policy of each kind, saved; the load tests corrupt copies of it."""
    states, actions = rotation_data(100, seed=2)
    paths = {}
    for policy in (BCPolicy(hidden=(8, 8), steps=5), MDNPolicy(n_components=2, hidden=(8, 8),
                                                               steps=5)):
        paths[policy.kind] = tmp_path_factory.mktemp(policy.kind) / 'policy'
        policy.fit(states, actions).save(paths[policy.kind])
    return paths


def copy_policy(src, dst):
    dst.mkdir()
    for name in ('config.json', 'weights.safetensors'):
        (dst / name).write_bytes((src / name).read_bytes())
    return dst


# -- BC: what it learns ------------------------------------------------------------------------

def test_bc_fits_a_rotation(bc_rotation):
    states, actions = rotation_data(500, seed=10)
    err = np.abs(bc_rotation.predict(states) - actions)
    assert err.mean() < 0.005
    assert err.max() < 0.05


def test_numpy_predict_equals_the_torch_network(bc_rotation):
    states, _ = rotation_data(200, seed=11)
    np.testing.assert_allclose(bc_rotation.predict(states), torch_actions(bc_rotation, states),
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(bc_rotation.predict(states[3]),
                               torch_actions(bc_rotation, states[3])[0], rtol=0, atol=1e-6)


def test_predict_shapes_and_bad_states(bc_rotation):
    single = bc_rotation.predict([0.1, -0.2])
    assert single.shape == (2,) and single.dtype == np.float64
    batch = bc_rotation.predict(np.zeros((7, 2)))
    assert batch.shape == (7, 2) and batch.dtype == np.float64
    np.testing.assert_array_equal(bc_rotation.predict(np.array([[0.1, -0.2]]))[0], single)
    for bad in (np.zeros(3), np.zeros((4, 3)), np.zeros((2, 2, 2)), 1.0):
        with pytest.raises(DataError, match='shape'):
            bc_rotation.predict(bad)
    with pytest.raises(DataError, match='NaN'):
        bc_rotation.predict([np.nan, 0.0])


def test_normalisation_makes_predictions_scale_with_the_axes():
    states, actions = rotation_data(1000, seed=3)
    s_scale, s_shift = np.array([1000.0, 0.01]), np.array([5.0, -3.0])
    a_scale = np.array([0.1, 50.0])
    base = BCPolicy(steps=300, random_state=0).fit(states, actions)
    scaled = BCPolicy(steps=300, random_state=0).fit(states * s_scale + s_shift,
                                                     actions * a_scale)
    test, _ = rotation_data(100, seed=12)
    np.testing.assert_allclose(scaled.predict(test * s_scale + s_shift) / a_scale,
                               base.predict(test), rtol=0, atol=1e-6)


def test_same_random_state_same_policy_and_progress_is_reported():
    states, actions = rotation_data(200, seed=4)
    calls = []
    a = BCPolicy(steps=50, random_state=7, progress=lambda *args: calls.append(args))
    b = BCPolicy(steps=50, random_state=7)
    a.fit(states, actions)
    b.fit(states, actions)
    np.testing.assert_array_equal(a.predict(states), b.predict(states))
    assert len(calls) == 10 and calls[-1][:3] == ('BC policy', 50, 50)
    c = BCPolicy(steps=50, random_state=8).fit(states, actions)
    assert not np.array_equal(a.predict(states), c.predict(states))


# -- MDN: one mode instead of the average ------------------------------------------------------

def test_mdn_picks_one_mode_where_bc_averages(bimodal_policies):
    mdn, bc = bimodal_policies
    states, _ = bimodal_data(200, seed=13)
    right = states[np.abs(states[:, 0] - 0.6) < 0.3]
    left = states[np.abs(states[:, 0] + 0.6) < 0.3]
    mdn_right, bc_right = mdn.predict(right), bc.predict(right)
    assert np.all(np.abs(np.abs(mdn_right[:, 1]) - 1.0) < 0.1)
    assert np.all(np.abs(bc_right[:, 1]) < 0.25)
    np.testing.assert_allclose(mdn_right[:, 0], -0.5, atol=0.1)
    np.testing.assert_allclose(mdn.predict(left), np.tile([-0.5, 0.0], (len(left), 1)),
                               atol=0.1)


def test_mdn_mixture_holds_both_choices(bimodal_policies):
    mdn, _ = bimodal_policies
    weights, means, scales = mdn.mixture(np.array([[0.6, 0.0], [0.5, -0.5]]))
    assert weights.shape == (2, 5) and means.shape == scales.shape == (2, 5, 2)
    np.testing.assert_allclose(weights.sum(axis=1), 1.0)
    up = (weights * (means[:, :, 1] > 0.5)).sum(axis=1)
    down = (weights * (means[:, :, 1] < -0.5)).sum(axis=1)
    np.testing.assert_allclose(up, 0.5, atol=0.15)
    np.testing.assert_allclose(down, 0.5, atol=0.15)
    assert np.all(scales > 0)
    w1, m1, s1 = mdn.mixture([0.6, 0.0])
    np.testing.assert_allclose(w1, weights[0])
    np.testing.assert_allclose(m1, means[0])
    np.testing.assert_allclose(s1, scales[0])


def test_mdn_numpy_predict_equals_the_torch_network(bimodal_policies):
    mdn, _ = bimodal_policies
    states, _ = bimodal_data(200, seed=14)
    np.testing.assert_allclose(mdn.predict(states), torch_actions(mdn, states), rtol=0,
                               atol=1e-6)
    np.testing.assert_allclose(mdn.predict(states[5]), torch_actions(mdn, states[5])[0],
                               rtol=0, atol=1e-6)
    assert mdn.predict(states[5]).shape == (2,)


# -- saving and loading ------------------------------------------------------------------------

def test_save_load_round_trip(bc_rotation, bimodal_policies, tmp_path):
    states, _ = rotation_data(100, seed=15)
    for i, policy in enumerate((bc_rotation, *bimodal_policies)):
        path = tmp_path / str(i) / 'nested' / 'policy'
        assert policy.save(path) == str(path)
        assert sorted(os.listdir(path)) == ['config.json', 'weights.safetensors']
        loaded = load_policy(path)
        assert type(loaded) is type(policy)
        assert loaded.get_params() == dict(policy.get_params(), hidden=tuple(policy.hidden))
        np.testing.assert_array_equal(loaded.predict(states), policy.predict(states))
        np.testing.assert_array_equal(loaded.predict(states[0]), policy.predict(states[0]))
        assert loaded.state_names_ == policy.state_names_
        assert loaded.train_loss_ == policy.train_loss_
        assert type(policy).load(path).kind == policy.kind
    config = json.loads((tmp_path / '0' / 'nested' / 'policy' / 'config.json').read_text())
    assert config['kind'] == 'bc' and config['format_version'] == 2
    assert config['state_names'] == ['x', 'y'] and config['action_names'] == ['vx', 'vy']
    assert config['hyperparameters']['hidden'] == [64, 64]
    assert 'progress' not in config['hyperparameters']


def test_save_overwrites_an_existing_policy(bc_rotation, bimodal_policies, tmp_path):
    path = tmp_path / 'policy'
    bc_rotation.save(path)
    mdn, _ = bimodal_policies
    mdn.save(path)
    assert sorted(os.listdir(path)) == ['config.json', 'weights.safetensors']
    assert isinstance(load_policy(path), MDNPolicy)
    with pytest.raises(ConfigError, match="kind is 'mdn', expected 'bc'"):
        BCPolicy.load(path)


def test_save_to_a_file_raises_config_error(bc_rotation, tmp_path):
    target = tmp_path / 'file'
    target.write_text('x')
    with pytest.raises(ConfigError, match=str(target)):
        bc_rotation.save(target)


def test_a_loaded_policy_runs_without_torch(saved_tiny):
    code = ('import sys; from umanip_ros.core.policy import load_policy; '
            f'p = load_policy({str(saved_tiny["mdn"])!r}); p.predict([0.0, 0.0]); '
            'assert "torch" not in sys.modules, "torch was imported"')
    env = dict(os.environ, PYTHONPATH=REPO)
    result = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr


def _edit_config(path, edit):
    config = json.loads((path / 'config.json').read_text())
    edit(config)
    (path / 'config.json').write_text(json.dumps(config))


def _corrupt(case, path):
    cfg, weights = path / 'config.json', path / 'weights.safetensors'
    if case == 'no config':
        cfg.unlink()
    elif case == 'config not json':
        cfg.write_text('{"kind": "bc", ')
    elif case == 'config binary':
        cfg.write_bytes(b'\xff\xfe\x00\x01')
    elif case == 'config not an object':
        cfg.write_text('[1, 2]')
    elif case == 'config nested deeply':
        cfg.write_text('[' * 100_000 + ']' * 100_000)
    elif case == 'config huge integer':
        cfg.write_text('1' * 5000)
    elif case == 'config too large':
        # Valid JSON: today's config followed by 1 MiB of white space.
        cfg.write_text(cfg.read_text() + ' ' * (1 << 20))
    elif case == 'kind a list':
        _edit_config(path, lambda c: c.update(kind=['bc']))
    elif case == 'names a number':
        _edit_config(path, lambda c: c.update(action_names=2))
    elif case == 'unknown kind':
        _edit_config(path, lambda c: c.update(kind='gpt'))
    elif case == 'newer format':
        _edit_config(path, lambda c: c.update(format_version=99))
    elif case == 'missing hyperparameter':
        _edit_config(path, lambda c: c['hyperparameters'].pop('steps'))
    elif case == 'bad hyperparameter':
        _edit_config(path, lambda c: c['hyperparameters'].update(hidden=[8, -1]))
    elif case == 'bad normaliser':
        _edit_config(path, lambda c: c['state_normalizer'].update(scale=[1.0]))
    elif case == 'zero scale':
        _edit_config(path, lambda c: c['action_normalizer'].update(scale=[0.0, 1.0]))
    elif case == 'names mismatch':
        _edit_config(path, lambda c: c.update(state_names=['x', 'y', 'z']))
    elif case == 'shape mismatch':
        _edit_config(path, lambda c: c['hyperparameters'].update(hidden=[8, 16]))
    elif case == 'n_states mismatch':
        _edit_config(path, lambda c: c.update(n_states=3, state_names=None,
                                              state_normalizer={'center': [0, 0, 0],
                                                                'scale': [1, 1, 1]}))
    elif case == 'fewer layers':
        _edit_config(path, lambda c: c['hyperparameters'].update(hidden=[8]))
    elif case == 'no weights':
        weights.unlink()
    elif case == 'weights garbage':
        weights.write_bytes(b'not a safetensors file at all')
    elif case == 'weights truncated':
        weights.write_bytes(weights.read_bytes()[:-16])
    elif case == 'weights empty':
        weights.write_bytes(b'')
    elif case == 'weights header too large':
        # A valid file whose header carries 2 MiB of metadata (the library reads up to 100 MB).
        data = weights.read_bytes()
        n = int.from_bytes(data[:8], 'little')
        header = json.loads(data[8:8 + n])
        header['__metadata__']['padding'] = 'x' * (2 << 20)
        header = json.dumps(header).encode()
        weights.write_bytes(len(header).to_bytes(8, 'little') + header + data[8 + n:])
    elif case == 'weights a directory':
        weights.unlink()
        weights.mkdir()
    else:
        raise AssertionError(case)


LOAD_CASES = {
    'no config': 'missing', 'config not json': 'JSON', 'config binary': 'JSON',
    'config not an object': 'JSON object', 'config nested deeply': 'nested too deeply',
    'config huge integer': 'JSON', 'config too large': 'larger than',
    'kind a list': 'unknown kind', 'names a number': 'action_names',
    'weights header too large': 'header', 'unknown kind': 'unknown kind',
    'newer format': 'format_version', 'missing hyperparameter': 'hyperparameters',
    'bad hyperparameter': 'hidden', 'bad normaliser': 'state_normalizer',
    'zero scale': 'action_normalizer', 'names mismatch': 'state_names',
    'shape mismatch': 'shape', 'n_states mismatch': 'shape', 'fewer layers': 'tensors',
    'no weights': 'missing', 'weights garbage': 'safetensors',
    'weights truncated': 'safetensors', 'weights empty': 'safetensors',
    'weights a directory': 'safetensors',
}


@pytest.mark.parametrize('kind', ['bc', 'mdn'])
@pytest.mark.parametrize('case', sorted(LOAD_CASES))
def test_every_bad_policy_directory_raises_config_error(saved_tiny, tmp_path, kind, case):
    path = copy_policy(saved_tiny[kind], tmp_path / 'policy')
    _corrupt(case, path)
    with pytest.raises(ConfigError, match=LOAD_CASES[case]) as info:
        load_policy(path)
    assert str(path) in str(info.value)


def test_a_fifo_for_config_is_refused_without_waiting_for_a_writer(saved_tiny, tmp_path):
    path = copy_policy(saved_tiny['bc'], tmp_path / 'policy')
    (path / 'config.json').unlink()
    os.mkfifo(path / 'config.json')
    raised = []

    def load():
        with pytest.raises(ConfigError, match='not a regular file') as info:
            load_policy(path)
        raised.append(info.value)

    loader = threading.Thread(target=load, daemon=True)
    loader.start()
    loader.join(timeout=30)
    if loader.is_alive():
        # Opening a FIFO blocks until a writer comes: be that writer, so the thread ends.
        os.close(os.open(path / 'config.json', os.O_WRONLY))
    assert raised, 'load_policy waited on the FIFO'


def test_missing_directory_raises_config_error(tmp_path):
    for path in (tmp_path / 'nope', tmp_path / 'nope' / 'deeper'):
        with pytest.raises(ConfigError, match='no such policy directory') as info:
            load_policy(path)
        assert str(path) in str(info.value)
    with pytest.raises(ConfigError, match=str(tmp_path / 'nope')):
        MDNPolicy.load(tmp_path / 'nope')


# -- fit and predict reject bad input ------------------------------------------------------------

@pytest.mark.parametrize('cls', [BCPolicy, MDNPolicy])
def test_fit_rejects_bad_data(cls):
    states, actions = rotation_data(50, seed=5)
    nan_states = states.copy()
    nan_states[7, 1] = np.nan
    with pytest.raises(DataError, match='NaN'):
        cls(steps=2).fit(nan_states, actions)
    inf_actions = actions.copy()
    inf_actions[3, 0] = np.inf
    with pytest.raises(DataError, match='NaN or inf'):
        cls(steps=2).fit(states, inf_actions)
    with pytest.raises(DataError, match='rows'):
        cls(steps=2).fit(states, actions[:-1])
    with pytest.raises(DataError, match='2-D'):
        cls(steps=2).fit(states[:, 0], actions)
    with pytest.raises(DataError, match='state_names'):
        cls(steps=2).fit(states, actions, state_names=('x',))


@pytest.mark.parametrize('params', [
    {'hidden': (64, 0)}, {'hidden': 64}, {'steps': 0}, {'batch_size': 1.5}, {'lr': -1.0},
    {'random_state': 'seed'}, {'progress': 'print'},
])
def test_fit_rejects_bad_hyperparameters(params):
    states, actions = rotation_data(20, seed=6)
    name = next(iter(params))
    with pytest.raises(ConfigError, match=name):
        BCPolicy(**params).fit(states, actions)
    with pytest.raises(ConfigError, match=name):
        MDNPolicy(**params).fit(states, actions)


@pytest.mark.parametrize('params', [{'n_components': 0}, {'min_scale': 0.0}])
def test_mdn_rejects_bad_hyperparameters(params):
    states, actions = rotation_data(20, seed=6)
    with pytest.raises(ConfigError, match=next(iter(params))):
        MDNPolicy(**params).fit(states, actions)


def test_unfitted_policy_refuses_to_predict_or_save(tmp_path):
    for policy in (BCPolicy(), MDNPolicy()):
        with pytest.raises(UmanipError, match='not fitted'):
            policy.predict([0.0, 0.0])
        with pytest.raises(UmanipError, match='not fitted'):
            policy.save(tmp_path / 'p')
    assert not (tmp_path / 'p').exists()


def test_correction_pulls_a_drifted_state_back_onto_the_path():
    # An L-shaped path: along x at y = 0, then up along y at x = 0.4, at constant speed.  A state
    # 2 cm beside the first leg should be steered back toward it, and only with the correction.
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 0.4, 200)
    leg1 = np.stack([t, np.zeros_like(t)], 1)
    leg2 = np.stack([np.full_like(t, 0.4), t], 1)
    states = np.tile(np.concatenate([leg1, leg2]), (5, 1))
    states = states + rng.normal(0.0, 0.002, states.shape)
    actions = np.tile(np.concatenate([np.tile([0.05, 0.0], (200, 1)),
                                      np.tile([0.0, 0.05], (200, 1))]), (5, 1))
    names = dict(state_names=('x', 'y'), action_names=('vx', 'vy'))
    pulled = BCPolicy(random_state=0).fit(states, actions, **names)
    plain = BCPolicy(random_state=0, correction=0.0).fit(states, actions, **names)
    off = np.array([[0.15, 0.02], [0.15, -0.02]])
    vy = pulled.predict(off)[:, 1]
    assert vy[0] < -0.005 and vy[1] > 0.005
    assert np.abs(plain.predict(off)[:, 1]).max() < np.abs(vy).min()
    # Without names nothing pairs a position with its velocity: no correction.
    unnamed = BCPolicy(random_state=0).fit(states, actions)
    np.testing.assert_allclose(unnamed.predict(off), plain.predict(off), atol=1e-6)


def test_a_format_1_policy_still_loads(tmp_path, bc_rotation):
    path = bc_rotation.save(tmp_path / 'p')
    config = json.loads((tmp_path / 'p' / 'config.json').read_text())
    config['format_version'] = 1
    del config['hyperparameters']['correction']
    (tmp_path / 'p' / 'config.json').write_text(json.dumps(config))
    loaded = load_policy(path)
    assert loaded.correction == 0.0
    np.testing.assert_array_equal(loaded.predict(np.zeros(2)), bc_rotation.predict(np.zeros(2)))
