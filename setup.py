"""Build hook for the optional compiled kernel; all metadata lives in pyproject.toml.

``bench.analysis._kernels`` holds the single-pass levels of the Allan-family octave cascade. It
is optional: without a C compiler the install still succeeds and ``bench.analysis.allan`` runs
the same statistics in numpy (``bench --version`` says which one is in use).
"""

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext


class BuildExt(build_ext):
    """gcc/clang: ``-fno-wrapv`` undoes the ``-fwrapv`` of CPython's own CFLAGS for this file.

    With wrapping signed arithmetic the compiler cannot simplify the index arithmetic of the
    inner loops (measured: 0.23 s against 0.14 s for the 22 MDEV levels of 1e7 samples). The
    kernel's signed arithmetic never overflows: indices are bounded by the array length and
    allan.py checks the integer bound before each level.
    """

    def build_extensions(self) -> None:
        if self.compiler.compiler_type in ("unix", "mingw32", "cygwin"):
            for ext in self.extensions:
                ext.extra_compile_args = [*ext.extra_compile_args, "-O2", "-fno-wrapv"]
        super().build_extensions()


setup(
    ext_modules=[
        Extension(
            "bench.analysis._kernels",
            sources=["bench/analysis/_kernels.c"],
            optional=True,
        )
    ],
    cmdclass={"build_ext": BuildExt},
)
