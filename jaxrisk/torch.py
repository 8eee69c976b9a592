"""PyTorch interop: call the scorer, map and costmap queries on ``torch.Tensor`` s.

World models and planners written in PyTorch (DINO-WM, diffusion policies, ...) hand
their imagined frames, features or held-object paths to jaxrisk without NumPy copies:
tensors cross through DLPack, zero-copy where the device is shared (CPU tensors to JAX's
CPU backend, CUDA tensors to a CUDA-enabled JAX on the same GPU), and results come back as
tensors on the device of the inputs (``pip install 'jaxrisk[torch]'``)::

    import jaxrisk, jaxrisk.torch as jt

    held = jaxrisk.held_objects(bundle, names=["solo cup"])
    rmap = jaxrisk.build_risk_map(bundle, features, depth, held, intrinsics=K)
    paths = world_model.imagine(state, actions)          # torch [N, T, 1, 3], metres
    result = jt.map_trajectory_values(rmap, paths)       # a ScoreResult of tensors
    best = paths[result.ranking[0, 0]]                   # the safest imagined rollout

    scorer = jt.TorchScorer(jaxrisk.Scorer(bundle))      # predicted feature grids
    knife = jaxrisk.held_objects(bundle, names=["knife"])
    values = scorer(pred_features, pred_depth, knife).trajectory_values  # torch [b, m]

Conventions: a tensor that needs a gradient is detached (jaxrisk's gradients are JAX's:
``jax.grad`` the same functions); a non-contiguous tensor is made contiguous (a copy); a
tensor on a device JAX does not have (a CUDA tensor with CPU-only JAX) goes through host
memory once, with one warning, and its results return to that device. JAX arrays are
immutable: do not write into a tensor in place while a call that reads it runs, nor into
a tensor :func:`to_torch` made of a map's or a bundle's leaves (``copy=True`` for one of
its own). Dtypes are kept (float32, bfloat16, int32, bool), except float64, int64 and
complex128, which JAX reads as float32, int32 and complex64 unless ``jax_enable_x64`` is on
(an error about such an input names the dtype it was given).
"""

import contextvars
import warnings
from collections.abc import Callable
from functools import wraps

import jax

# inside a wrapped call: what its tensors were read as (for its error messages)
_read_as: contextvars.ContextVar[list[str] | None] = contextvars.ContextVar("read_as", default=None)


def _narrowed():
    torch = _torch()
    return {torch.float64: "float32", torch.int64: "int32", torch.complex128: "complex64"}


INSTALL = "pip install 'jaxrisk[torch]' (PyTorch; a CPU build: --index-url of PyTorch's CPU wheels)"
_warned: set[str] = set()


def _torch():
    try:
        import torch
    except ImportError as err:
        raise ImportError(f"jaxrisk.torch needs PyTorch: {INSTALL}") from err
    return torch


def _jax_device_for(tensor):
    """The JAX device sharing the tensor's memory, or None."""
    kind = tensor.device.type
    if kind == "cpu":
        return jax.devices("cpu")[0]
    if kind == "cuda":
        try:
            gpus = jax.devices("gpu")
        except RuntimeError:
            return None
        index = tensor.device.index or 0
        return gpus[index] if index < len(gpus) else None
    return None


def to_jax(tensor) -> jax.Array:
    """A ``torch.Tensor`` as a JAX array, zero-copy through DLPack where JAX has the
    tensor's device (module docstring for the conventions); anything else is returned as
    it is, so pytrees of mixed leaves convert with :func:`tree_to_jax`."""
    torch = _torch()
    if not isinstance(tensor, torch.Tensor):
        return tensor
    t = tensor.detach()
    if _jax_device_for(t) is None:
        where = str(t.device)
        if where not in _warned:
            _warned.add(where)
            warnings.warn(
                f"jaxrisk.torch: JAX has no device for tensors on {where!r} "
                f"(JAX devices: {[str(d) for d in jax.devices()]}); they are copied through "
                "host memory",
                stacklevel=3,
            )
        t = t.cpu()
    if not t.is_contiguous():
        t = t.contiguous()
    narrowed = _narrowed()
    if not jax.config.jax_enable_x64 and t.dtype in narrowed:
        read_as = narrowed[t.dtype]
        if (notes := _read_as.get()) is not None:
            notes.append(f"a {t.dtype} tensor {list(t.shape)} is read as {read_as}")
        t = t.to(getattr(torch, read_as))  # JAX would narrow it anyway, with a warning a call
    return jax.dlpack.from_dlpack(t)


def to_torch(array, device=None, *, copy: bool = False):
    """A JAX array as a ``torch.Tensor``, moved to ``device`` when given and different;
    other leaves are returned as they are.

    Zero-copy through DLPack: the tensor *is* the array's memory. JAX arrays are immutable
    and a map or bundle is frozen, so never write into such a tensor in place (``+=``,
    ``[...] =``, ``.clamp_()``): it would change ``rmap.points`` under every later query.
    ``copy=True`` gives a tensor of its own.
    """
    torch = _torch()
    if not isinstance(array, jax.Array):
        return array
    out = torch.from_dlpack(array)
    if copy:
        out = out.clone()
    if device is not None and out.device != torch.device(device):
        out = out.to(device)
    return out


def tree_to_jax(tree):
    """Every tensor leaf of ``tree`` as a JAX array (:func:`to_jax`)."""
    torch = _torch()
    return jax.tree.map(to_jax, tree, is_leaf=lambda x: isinstance(x, torch.Tensor))


def tree_to_torch(tree, device=None):
    """Every JAX-array leaf of ``tree`` as a tensor (:func:`to_torch`)."""
    return jax.tree.map(lambda x: to_torch(x, device), tree)


def _device_of(tree):
    torch = _torch()
    leaves = [x for x in jax.tree.leaves(tree, is_leaf=lambda x: isinstance(x, torch.Tensor))]
    tensors = [x for x in leaves if isinstance(x, torch.Tensor)]
    return tensors[0].device if tensors else None


def wrap(fn: Callable) -> Callable:
    """``fn`` (any jaxrisk function of pytrees) called on tensors: tensor arguments to JAX
    (:func:`to_jax`), array results back to tensors on the first tensor argument's device.

    Example: ``jaxrisk.torch.wrap(jaxrisk.maps.buffer.trajectory_clearance)(rmap, buffer, paths)``.
    """

    @wraps(fn)
    def call(*args, **kwargs):
        device = _device_of((args, kwargs))
        token = _read_as.set([])
        try:
            jax_args, jax_kwargs = tree_to_jax(args), tree_to_jax(kwargs)
            notes = _read_as.get()
            try:
                out = fn(*jax_args, **jax_kwargs)
            except (ValueError, TypeError) as err:  # name the dtype the user gave
                if notes:
                    raise type(err)(
                        f"{err} (note: {'; '.join(notes)} — JAX without jax_enable_x64)"
                    ) from err
                raise
        finally:
            _read_as.reset(token)
        return tree_to_torch(out, device)

    return call


def _on_tensors(name: str, module: str, shapes: str) -> Callable:
    """The query ``name`` of ``jaxrisk.maps.<module>`` wrapped by :func:`wrap`."""

    def call(target, positions):
        from jaxrisk.maps import costmap, query

        fn = getattr(query if module == "query" else costmap, name)
        return wrap(fn)(target, positions)

    call.__name__ = call.__qualname__ = name
    call.__doc__ = f":func:`jaxrisk.maps.{module}.{name}` on tensors: {shapes}."
    return call


map_trajectory_values = _on_tensors(
    "map_trajectory_values", "query", "``trajectories [N, T, m, 3]`` → a ScoreResult of tensors"
)
map_frame_values = _on_tensors("map_frame_values", "query", "``positions [..., m, 3]``")
costmap_trajectory_values = _on_tensors(
    "costmap_trajectory_values", "costmap", "``trajectories [N, T, m, 3]``"
)
costmap_frame_values = _on_tensors("costmap_frame_values", "costmap", "``positions [..., m, 3]``")


class TorchScorer:
    """A :class:`jaxrisk.Scorer` or :class:`jaxrisk.RGBDScorer` called with tensors.

    ``scorer(features_or_rgb, depth, held, intrinsics=..., held_position=..., valid=...)``
    takes tensors (``held``: :class:`jaxrisk.HeldObjects`) and returns a
    :class:`jaxrisk.ScoreResult` of tensors on the inputs' device.

    Args:
        scorer: the JAX scorer (its bundle, config and compiled programs).
    """

    def __init__(self, scorer):
        self.scorer = scorer

    def __call__(self, frames, depth, held, **kwargs):
        return wrap(self.scorer)(frames, depth, held, **kwargs)


def wrap_world_model(
    model: Callable, grid: tuple[int, int, int], image: tuple[int, int]
) -> Callable:
    """A PyTorch world model as the JAX function planners on imagined frames take.

    ``model(scene, controls)`` is yours: ``scene`` the tensors of your state pytree (what
    :class:`jaxrisk.plan.ImaginedParams` carries as ``scene``), ``controls`` a tensor
    ``[N, T, d]`` of ``N`` candidates; it returns ``(features [N, T, h, w, c], depth
    [N, T, H, W], held_position [N, T, 3])`` tensors (any device; run under
    ``torch.no_grad``). The result is ``(scene, controls[T, d]) -> (features, depth,
    held_position)`` for :func:`jaxrisk.plan.imagined_problem`: it calls your model
    through ``jax.pure_callback``, so it runs inside the planner's ``jit``, and under the
    planner's ``vmap`` over candidates your model is called **once** per iteration with
    all ``N`` of them. Values only: ``jax.grad`` cannot pass through PyTorch here (MPPI and
    CEM need none), and the scene is the same for every candidate (no ``vmap`` over
    scenes). ``grid``: ``(h, w, c)`` of the feature grids, ``image``: ``(H, W)`` of the
    depth images.

        model = jaxrisk.torch.wrap_world_model(wm, (h, w, c), (H, W))
        problem = jaxrisk.plan.imagined_problem(model, max_step=0.03)
    """
    torch = _torch()
    import jax.numpy as jnp
    import numpy as np

    h, w, c = (int(x) for x in grid)
    height, width = (int(x) for x in image)

    def host(scene, controls):
        batched = controls.ndim == 3  # under vmap: every input has a leading axis
        if batched:
            scene = jax.tree.map(lambda x: x[0], scene)  # the unbatched scene, expanded
        u = np.asarray(controls, np.float32)
        u = u if batched else u[None]
        with torch.no_grad():
            out = model(jax.tree.map(torch.from_numpy, jax.tree.map(np.array, scene)),
                        torch.from_numpy(u))  # fmt: skip
        arrays = [np.asarray(t.detach().cpu().numpy(), np.float32) for t in out]
        return tuple(a if batched else a[0] for a in arrays)

    def imagine(scene, controls):
        steps = controls.shape[-2]
        lead = controls.shape[:-2]
        shapes = (
            jax.ShapeDtypeStruct((*lead, steps, h, w, c), jnp.float32),
            jax.ShapeDtypeStruct((*lead, steps, height, width), jnp.float32),
            jax.ShapeDtypeStruct((*lead, steps, 3), jnp.float32),
        )
        return jax.pure_callback(host, shapes, scene, controls, vmap_method="expand_dims")

    return imagine
