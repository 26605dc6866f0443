"""Small torch building blocks shared by the uncertainty estimator and the policies.

Training runs a fixed budget of minibatch steps instead of epochs, so that the cost of a fit is
bounded whatever the number of samples (10 demonstrations or a million samples).
"""

import contextlib
import time

import numpy as np
import torch
from torch import nn


def mlp(n_in, n_out, hidden=(64, 64), activation=nn.Tanh):
    """A plain fully connected network ``n_in -> hidden... -> n_out``."""
    layers, width = [], n_in
    for h in hidden:
        layers += [nn.Linear(width, h), activation()]
        width = h
    layers.append(nn.Linear(width, n_out))
    return nn.Sequential(*layers)


@contextlib.contextmanager
def torch_threads(n=1):
    """Run torch on ``n`` threads inside the block.

    These networks are tiny: with more than one thread, synchronisation costs more than the
    arithmetic, and on a loaded 2-core machine a minibatch step becomes several times slower.
    """
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def seed_everything(random_state):
    """Return a torch Generator seeded from ``random_state`` and seed torch's global RNG too."""
    seed = 0 if random_state is None else int(random_state)
    torch.manual_seed(seed)
    g = torch.Generator()
    g.manual_seed(seed)
    return g


def train(params, loss_fn, tensors, steps, batch_size=512, lr=3e-3, generator=None,
          progress=None, label='training'):
    """Minimise ``loss_fn(*batch)`` over minibatches drawn from ``tensors`` for ``steps`` steps.

    Parameters
    ----------
    params : iterable of torch.nn.Parameter
        What the optimiser updates (a frozen head is simply left out).
    loss_fn : callable
        Takes one minibatch slice of each tensor, returns a scalar loss.
    tensors : sequence of torch.Tensor
        Aligned along the first dimension.
    progress : callable, optional
        ``progress(label, step, steps, loss, eta_s)`` called about ten times per fit.

    Returns
    -------
    float
        The mean loss over the last tenth of the steps.
    """
    params = list(params)
    opt = torch.optim.Adam(params, lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(steps, 1), eta_min=lr * 0.05)
    n = len(tensors[0])
    batch_size = min(batch_size, n)
    report_every = max(steps // 10, 1)
    tail_from = steps - max(steps // 10, 1)
    tail = []
    t0 = time.monotonic()
    with torch_threads(1):
        for step in range(steps):
            idx = torch.randint(0, n, (batch_size,), generator=generator)
            loss = loss_fn(*(t[idx] for t in tensors))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            if step >= tail_from:
                tail.append(loss.item())
            if progress is not None and ((step + 1) % report_every == 0 or step + 1 == steps):
                elapsed = time.monotonic() - t0
                eta = elapsed / (step + 1) * (steps - step - 1)
                progress(label, step + 1, steps, float(loss.item()), eta)
    return float(np.mean(tail)) if tail else float('nan')


def to_tensor(x):
    return torch.as_tensor(np.asarray(x, dtype=np.float32))


def predict_batched(model, x, batch_size=65536):
    """Evaluate ``model`` on a numpy array in chunks, without autograd, returning numpy."""
    out = []
    with torch.no_grad():
        for i in range(0, len(x), batch_size):
            out.append(model(to_tensor(x[i:i + batch_size])).numpy())
    return np.concatenate(out, axis=0) if out else np.zeros((0,))
