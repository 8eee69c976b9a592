"""A call's compile time from one run, against running it twice."""

import jax
import jax.numpy as jnp

from jaxrisk.cli.timing import timed


def test_compile_time_is_counted_once_and_is_part_of_the_total():
    @jax.jit
    def f(x):
        return jnp.tanh(x @ x.T).sum()

    x = jnp.ones((64, 64))
    out, first = timed(f, x)
    assert float(out) == float(f(x))
    assert 0 < first.compile <= first.total and first.run == first.total - first.compile
    _, again = timed(f, x)  # compiled: nothing to trace or compile
    assert again.compile == 0 and again.run == again.total


def test_nested_calls_each_see_their_compilations():
    g = jax.jit(lambda x: x * 2)
    h = jax.jit(lambda x: x + 1)

    def both(x):
        _, inner = timed(g, x)
        return h(x), inner

    (_, inner), outer = timed(both, jnp.ones(3))
    assert inner.compile > 0 and outer.compile > inner.compile
