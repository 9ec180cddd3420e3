"""The one compiled module, the chroma transfer's window sums; pyproject.toml holds the rest.

AVX-512, or AVX2 + FMA, where the CPU has them: the module picks its code per call (target
attributes in _transfer.c), so the build needs no -march and runs on any x86-64."""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "specdenoise._transfer",
            ["src/specdenoise/_transfer.c"],
            depends=["src/specdenoise/_transfer_kernel.h"],
            extra_compile_args=["-O3", "-ffp-contract=fast"],
        )
    ]
)
