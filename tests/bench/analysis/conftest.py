"""Every Allan-family test here runs on both implementations of the octave cascade.

``allan_kernel`` is autouse and parametrized by ``pytest_generate_tests``: each test runs once
with the compiled kernel and once with the numpy one, unless it carries
``@pytest.mark.kernels(...)`` naming the ones that apply ("default" = whatever the package
uses, for tests the cascade does not touch). Without the compiled kernel (no C compiler at
install) its runs are skipped with that reason; ``BENCH_REQUIRE_KERNEL=1`` (set by ``.ci/run``)
turns the skip into a failure, so CI proves the kernel builds.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest

from bench.analysis import allan

BOTH = ("compiled", "numpy")


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    if "allan_kernel" not in metafunc.fixturenames:
        return
    marker = metafunc.definition.get_closest_marker("kernels")
    names = list(marker.args) if marker is not None else list(BOTH)
    metafunc.parametrize("allan_kernel", names, indirect=True)


@pytest.fixture(autouse=True)
def allan_kernel(request: pytest.FixtureRequest) -> Iterator[str]:
    name = str(getattr(request, "param", "default"))
    if name == "default":
        yield allan.kernel()
        return
    if name == "compiled" and not allan.compiled_available():
        if os.environ.get("BENCH_REQUIRE_KERNEL", "") not in ("", "0"):
            pytest.fail("BENCH_REQUIRE_KERNEL is set but bench.analysis._kernels is not built")
        pytest.skip("compiled kernel not built (no C compiler at install): numpy kernel only")
    previous = allan.use_kernel(name)
    try:
        yield name
    finally:
        allan.use_kernel(previous)
