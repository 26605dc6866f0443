"""The training building blocks: the step budget, Adam and its schedule, the hand-written
backward pass."""

import numpy as np
import pytest
import torch

from umanip_ros.core.policy import nets


def test_the_step_budget_shrinks_with_small_data_only():
    assert nets.step_budget(1_000_000, 256, 800) == 800
    assert nets.step_budget(10_000, 256, 800) == 800
    # 60 passes over 2000 samples in batches of 256 are 469 steps.
    assert nets.step_budget(2_000, 256, 800) == 469
    assert nets.step_budget(100, 256, 800) == nets.MIN_STEPS
    assert nets.step_budget(100, 256, 50) == 50          # never more than asked for


def test_cosine_schedule_runs_from_lr_to_a_twentieth():
    assert nets.cosine_lr(0.02, 0, 100) == pytest.approx(0.02)
    assert nets.cosine_lr(0.02, 100, 100) == pytest.approx(0.001)
    assert nets.cosine_lr(0.02, 50, 100) == pytest.approx(0.0105)


def test_adam_takes_the_steps_torch_adam_takes():
    torch.manual_seed(0)
    ours, theirs = (torch.nn.Linear(3, 2) for _ in range(2))
    theirs.load_state_dict(ours.state_dict())
    opt_ours = nets.Adam(ours.parameters())
    opt_theirs = torch.optim.Adam(theirs.parameters(), lr=0.01)
    x, y = torch.randn(64, 3), torch.randn(64, 2)
    for _ in range(20):
        for net, opt in ((ours, opt_ours), (theirs, opt_theirs)):
            opt.zero_grad()
            ((net(x) - y) ** 2).mean().backward()
            opt.step(0.01) if opt is opt_ours else opt.step()
    for a, b in zip(ours.parameters(), theirs.parameters()):
        np.testing.assert_allclose(a.detach().numpy(), b.detach().numpy(), rtol=1e-5, atol=1e-6)


def test_training_never_builds_a_torch_optimiser(monkeypatch):
    # torch.optim's first optimiser imports torch._dynamo, a second of start-up.
    def refuse(*args, **kwargs):
        raise AssertionError('torch.optim used')
    monkeypatch.setattr(torch.optim, 'Adam', refuse)
    net = nets.mlp(2, 2, (8,))
    x = torch.randn(32, 2)
    loss = nets.train(net, lambda out: (out ** 2).mean(), (x,), steps=5, batch_size=8)
    assert np.isfinite(loss)


def test_mlp_computes_what_nn_sequential_computes_and_saves_the_same_names():
    torch.manual_seed(0)
    net = nets.mlp(3, 2, (16, 8))
    plain = torch.nn.Sequential(*net)
    x = torch.randn(50, 3)
    torch.testing.assert_close(net(x), plain(x), rtol=0, atol=0)
    assert list(net.state_dict()) == list(plain.state_dict())
    (net(x) ** 2).mean().backward()
    assert all(p.grad is not None for p in net.parameters())


def test_after_training_each_parameter_has_its_own_storage_and_no_gradient():
    # The optimiser keeps the parameters in one flat buffer while it runs; a state dict whose
    # tensors shared memory would not save (safetensors refuses it).
    net = nets.mlp(2, 2, (8,))
    x = torch.randn(64, 2)
    nets.train(net, lambda out: (out ** 2).mean(), (x,), steps=3, batch_size=8)
    params = list(net.parameters())
    assert len({p.untyped_storage().data_ptr() for p in params}) == len(params)
    assert all(p.grad is None for p in params)


def test_adam_over_one_buffer_takes_the_steps_of_adam_per_parameter():
    torch.manual_seed(0)
    flat, plain = nets.mlp(3, 2, (5,)), nets.mlp(3, 2, (5,))
    plain.load_state_dict(flat.state_dict())
    opt = nets.Adam(flat.parameters())
    params = list(plain.parameters())
    m, v = [torch.zeros_like(p) for p in params], [torch.zeros_like(p) for p in params]
    x, y = torch.randn(32, 3), torch.randn(32, 2)
    for t in range(1, 11):
        opt.zero_grad()
        ((flat(x) - y) ** 2).mean().backward()
        opt.step(0.01)
        for p in params:
            p.grad = None
        ((plain(x) - y) ** 2).mean().backward()
        with torch.no_grad():
            for p, mi, vi in zip(params, m, v):
                mi.lerp_(p.grad, 0.1)
                vi.mul_(0.999).addcmul_(p.grad, p.grad, value=0.001)
                denom = vi.sqrt() / np.sqrt(1 - 0.999 ** t) + 1e-8
                p.addcdiv_(mi, denom, value=-0.01 / (1 - 0.9 ** t))
    for a, b in zip(flat.parameters(), plain.parameters()):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


@pytest.mark.filterwarnings('ignore:Using backward\\(\\) with create_graph=True')
def test_adam_refuses_gradients_that_backward_replaced_instead_of_adding_into():
    net = nets.mlp(2, 1, (4,))
    opt = nets.Adam(net.parameters())
    opt.zero_grad()
    (net(torch.randn(8, 2)) ** 2).mean().backward(create_graph=True)   # replaces the grads
    with pytest.raises(RuntimeError, match='no longer views of its buffer'):
        opt.step(0.01)


def _autograd_grads(net, loss):
    for p in net.parameters():
        p.grad = None
    loss.backward()
    return [p.grad.clone() for p in net.parameters()]


def _hand_grads(net, loss, x, *rest):
    for p in net.parameters():
        p.grad = torch.full_like(p, np.nan)       # every gradient must be written
    backprop = nets.Backprop(net, len(x))
    with torch.no_grad():
        backprop.backward(loss.grad(backprop.forward(x), *rest))
    return [p.grad.clone() for p in net.parameters()]


@pytest.mark.parametrize('n_in, n_out, hidden, batch', [
    (2, 2, (64, 64), 512), (3, 3, (64, 64), 256), (6, 2, (16, 8, 4), 77), (1, 1, (5,), 3)])
def test_backprop_by_hand_gives_the_bits_autograd_gives(n_in, n_out, hidden, batch):
    # Not close: equal.  The hand-written step must train exactly as autograd did, so that the
    # curation's decisions do not depend on which one ran.
    torch.manual_seed(0)
    net = nets.mlp(n_in, n_out, hidden)
    x, y = torch.randn(batch, n_in), torch.randn(batch, n_out)
    with torch.no_grad():
        torch.testing.assert_close(nets.Backprop(net, batch).forward(x), net(x), rtol=0, atol=0)
    for autograd_loss in (((net(x) - y) ** 2).mean(), torch.nn.functional.mse_loss(net(x), y)):
        expected = _autograd_grads(net, autograd_loss)
        for a, b in zip(_hand_grads(net, nets.MSE(), x, y), expected):
            torch.testing.assert_close(a, b, rtol=0, atol=0)
    with torch.no_grad():
        assert nets.MSE.value(net(x), y) == torch.nn.functional.mse_loss(net(x), y)


def test_training_by_hand_takes_the_steps_autograd_takes():
    torch.manual_seed(0)
    hand, auto = nets.mlp(3, 2, (16, 16)), nets.mlp(3, 2, (16, 16))
    auto.load_state_dict(hand.state_dict())
    x, y = torch.randn(300, 3), torch.randn(300, 2)
    results = []
    for net, loss in ((hand, nets.MSE()), (auto, lambda out, yb: ((out - yb) ** 2).mean())):
        gen = torch.Generator().manual_seed(1)
        noise = lambda xb, yb: (xb + 0.1 * torch.randn(xb.shape, generator=gen), yb)  # noqa: E731
        results.append(nets.train(net, loss, (x, y), steps=40, batch_size=64, generator=gen,
                                  augment=noise))
    assert results[0] == results[1]
    for a, b in zip(hand.parameters(), auto.parameters()):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_backprop_refuses_a_network_it_cannot_run_back():
    with pytest.raises(TypeError, match='linear layers with tanh'):
        nets.Backprop(nets.mlp(2, 2, (8,), activation=torch.nn.ReLU), 4)
    with pytest.raises(TypeError, match='linear layers with tanh'):
        nets.Backprop(torch.nn.Sequential(torch.nn.Linear(2, 2), torch.nn.Linear(2, 2)), 4)
