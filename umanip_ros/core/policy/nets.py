"""Small torch building blocks shared by the uncertainty estimator and the policies.

Training runs a budget of minibatch steps instead of epochs, so that the cost of a fit is
bounded whatever the number of samples (10 demonstrations or a million samples); a small data
set gets fewer steps (:func:`step_budget`), since many passes over the same few samples add
nothing but time.  The optimiser
is Adam with a cosine learning-rate schedule, written here in a few lines of torch rather than
taken from ``torch.optim``: the first ``torch.optim`` optimiser a process
builds imports ``torch._dynamo``, over a second of start-up that a curation of a few seconds
cannot afford, and an update over one flat buffer is also cheaper per step for these small
networks.  For the same reason a loss that knows its gradient (:class:`MSE`) is trained
without autograd: :class:`Backprop` runs the network forward and back by hand.
"""

import contextlib
import math
import time

import numpy as np
import torch
from torch import nn


class MLP(nn.Sequential):
    """``nn.Sequential`` whose forward calls each layer's ``forward`` directly.

    A module call goes through torch's hook machinery, which for these tiny layers costs as
    much as the arithmetic: one call per network instead of one per layer takes about a fifth
    off a training step.  The layers, their names and the state dict are those of
    ``nn.Sequential`` (saved policies load unchanged); hooks on the inner layers do not run.
    """

    def forward(self, x):
        for layer in self:
            x = layer.forward(x)
        return x


def mlp(n_in, n_out, hidden=(64, 64), activation=nn.Tanh):
    """A plain fully connected network ``n_in -> hidden... -> n_out``."""
    layers, width = [], n_in
    for h in hidden:
        layers += [nn.Linear(width, h), activation()]
        width = h
    layers.append(nn.Linear(width, n_out))
    return MLP(*layers)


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


class Adam:
    """Adam (Kingma and Ba) over a list of parameters, its learning rate given at every step.

    While the optimiser runs, the parameters and their gradients are views into one flat
    buffer each, so that an update is seven tensor operations whatever the number of layers
    (torch's foreach operations loop over the tensors on a CPU, one dispatch each).  The
    arithmetic is the same element by element.  :meth:`release` gives each parameter its own
    storage again (a saved state dict must not share memory); :func:`train` calls it.
    """

    def __init__(self, params, betas=(0.9, 0.999), eps=1e-8):
        self.params = list(params)
        self.beta1, self.beta2 = betas
        self.eps = eps
        total = sum(p.numel() for p in self.params)
        dtype = self.params[0].dtype if self.params else torch.float32
        self.flat = torch.empty(total, dtype=dtype)
        self.grad = torch.zeros(total, dtype=dtype)
        start = 0
        for p in self.params:
            end = start + p.numel()
            self.flat[start:end] = p.detach().reshape(-1)
            p.data = self.flat[start:end].view_as(p)
            p.grad = self.grad[start:end].view_as(p)   # backward adds into it in place
            start = end
        self._grad_ptrs = [p.grad.data_ptr() for p in self.params]
        self.m = torch.zeros(total, dtype=dtype)
        self.v = torch.zeros(total, dtype=dtype)
        self.t = 0

    def zero_grad(self):
        self.grad.zero_()

    @torch.no_grad()
    def step(self, lr):
        self.t += 1
        if self.t == 1 and any(p.grad is None or p.grad.data_ptr() != self._grad_ptrs[i]
                               for i, p in enumerate(self.params)):
            # A backward that replaced the gradients (create_graph, a hook) instead of adding
            # into them: the flat buffer would hold zeros and nothing would be learnt.
            raise RuntimeError('Adam: the gradients are no longer views of its buffer; '
                               'call backward without create_graph')
        self.m.lerp_(self.grad, 1.0 - self.beta1)
        self.v.mul_(self.beta2).addcmul_(self.grad, self.grad, value=1.0 - self.beta2)
        denom = self.v.sqrt().div_(math.sqrt(1.0 - self.beta2 ** self.t)).add_(self.eps)
        self.flat.addcdiv_(self.m, denom, value=-lr / (1.0 - self.beta1 ** self.t))

    def release(self):
        """Give every parameter its own storage and no gradient; the optimiser is done."""
        for p in self.params:
            p.data = p.data.clone()
            p.grad = None


#: A fit sees its data at most this many times, and takes at least ``MIN_STEPS`` steps.
MAX_EPOCHS = 60
MIN_STEPS = 300


def step_budget(n_samples, batch_size, steps):
    """The steps a fit of ``n_samples`` takes: ``steps`` at most, ``MAX_EPOCHS`` passes over the
    data at most, ``MIN_STEPS`` at least (never more than ``steps``)."""
    epochs = math.ceil(MAX_EPOCHS * n_samples / max(min(batch_size, n_samples), 1))
    return int(min(steps, max(MIN_STEPS, epochs)))


def cosine_lr(lr, step, steps, floor=0.05):
    """The learning rate at ``step`` of ``steps``: cosine from ``lr`` down to ``floor * lr``."""
    low = lr * floor
    return low + 0.5 * (lr - low) * (1.0 + math.cos(math.pi * step / max(steps, 1)))


class Backprop:
    """The forward and backward passes of an :class:`MLP` (linear layers with tanh between
    them) written out, into buffers allocated once for one batch size.

    autograd records a graph at every minibatch and walks it back node by node; for these
    small networks that bookkeeping costs a third of a training step.  Here the same ATen
    kernels run in the same order as in autograd's backward (``addmm`` forward; ``mm``, ``sum``
    and ``tanh_backward`` back), so the gradients are the same bits (``test_nets`` compares
    them).  :meth:`backward` writes each parameter's gradient into its ``grad`` in place (the
    views of the optimiser's buffer that :class:`Adam` sets).
    """

    def __init__(self, model, batch_size):
        layers = list(model)
        self.linear, between = layers[0::2], layers[1::2]
        if (not self.linear or len(self.linear) != len(between) + 1
                or not all(isinstance(layer, nn.Linear) for layer in self.linear)
                or not all(isinstance(layer, nn.Tanh) for layer in between)):
            raise TypeError('Backprop: a network of linear layers with tanh between them '
                            '(nets.mlp) was expected')
        self.out = [torch.empty(batch_size, layer.out_features) for layer in self.linear]
        self.hidden = [torch.empty_like(out) for out in self.out[:-1]]
        self.grad = [torch.empty_like(out) for out in self.out[:-1]]
        self.x = None

    def forward(self, x):
        """The network's output for the batch ``x`` (a buffer: valid until the next call)."""
        self.x = x
        for k, layer in enumerate(self.linear):
            out = torch.addmm(layer.bias, x, layer.weight.t(), out=self.out[k])
            if k < len(self.hidden):
                x = torch.tanh(out, out=self.hidden[k])
        return out

    def backward(self, grad):
        """Set the parameters' gradients, given ``grad``, the loss's gradient with respect to
        the output of the last :meth:`forward`."""
        for k in range(len(self.linear) - 1, -1, -1):
            layer = self.linear[k]
            inputs = self.hidden[k - 1] if k else self.x
            torch.mm(grad.t(), inputs, out=layer.weight.grad)
            torch.sum(grad, 0, out=layer.bias.grad)
            if k:
                grad = torch.mm(grad, layer.weight, out=self.grad[k - 1])
                _tanh_backward(grad, inputs, grad_input=grad)


_tanh_backward = torch.ops.aten.tanh_backward.grad_input


class MSE:
    """The mean squared error of a network's output, ``((out - target) ** 2).mean()``, with its
    gradient written out: the bits autograd gives for this loss and for ``mse_loss``."""

    @staticmethod
    def value(out, target):
        return ((out - target) ** 2).mean()

    @staticmethod
    def grad(out, target):
        d = out - target
        return d.mul_(2.0 / d.numel())


def train(model, loss, tensors, steps, batch_size=512, lr=3e-3, generator=None,
          progress=None, label='training', augment=None):
    """Minimise ``loss`` of ``model``'s output over minibatches drawn from ``tensors`` for
    ``steps`` steps.

    Parameters
    ----------
    model : MLP
        What the optimiser updates (a frozen head is simply not passed).
    loss : MSE-like or callable
        An object with ``value(out, *rest)`` and ``grad(out, *rest)``, the loss of the output
        ``out`` of one minibatch and its gradient (:class:`MSE`): the step runs without
        autograd (:class:`Backprop`).  Or a callable ``loss(out, *rest)`` returning a scalar
        tensor, which autograd differentiates.
    tensors : sequence of torch.Tensor
        Aligned along the first dimension: the network's input, then what the loss reads.
    augment : callable, optional
        ``augment(*batch)`` returns the minibatch the step uses instead (noise on the input,
        say); called once a step, after the minibatch is drawn.
    progress : callable, optional
        ``progress(label, step, steps, loss, eta_s)`` called about ten times per fit.

    Returns
    -------
    float
        The mean loss over the last tenth of the steps.
    """
    opt = Adam(model.parameters())
    n = len(tensors[0])
    batch_size = min(batch_size, n)
    backprop = Backprop(model, batch_size) if hasattr(loss, 'grad') else None
    report_every = max(steps // 10, 1)
    tail_from = steps - max(steps // 10, 1)
    tail = []
    t0 = time.monotonic()
    try:
        with torch_threads(1):
            for step in range(steps):
                idx = torch.randint(0, n, (batch_size,), generator=generator)
                batch = [t.index_select(0, idx) for t in tensors]
                if augment is not None:
                    batch = augment(*batch)
                x, *rest = batch
                report = progress is not None and ((step + 1) % report_every == 0
                                                   or step + 1 == steps)
                if backprop is None:
                    value = loss(model(x), *rest)
                    opt.zero_grad()
                    value.backward()
                else:
                    with torch.no_grad():
                        out = backprop.forward(x)
                        value = loss.value(out, *rest) if report or step >= tail_from else None
                        backprop.backward(loss.grad(out, *rest))
                opt.step(cosine_lr(lr, step, steps))
                if step >= tail_from:
                    tail.append(value.item())
                if report:
                    elapsed = time.monotonic() - t0
                    eta = elapsed / (step + 1) * (steps - step - 1)
                    progress(label, step + 1, steps, float(value.item()), eta)
    finally:
        opt.release()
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
