import pytest


@pytest.fixture
def jax_float32():
    """JAX's float32 mode for the test, whatever an earlier test left on (the JAX trainer turns
    x64 on for its float64 runs)."""
    jax = pytest.importorskip("jax")
    with jax.enable_x64(False):
        yield
