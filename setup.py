"""The compiled kernels (mvdesc/csrc/kernels.c) as an optional extension; everything else is in
pyproject.toml. Without a C compiler the package installs without them and runs the same kernels
through numba (mvdesc._native.available() says which)."""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "mvdesc._native_kernels",
            ["model/mvdesc/csrc/kernels.c"],
            # IEEE arithmetic as written: no contraction into FMA, no fast-math (the kernels must
            # give numba's and numpy's bits); errno-free sqrt so the loops vectorise
            extra_compile_args=["-O3", "-ffp-contract=off", "-fno-math-errno", "-fvisibility=hidden", "-std=c11"],
            optional=True,
        )
    ]
)
