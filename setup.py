"""The compiled modules, the chroma transfer's window sums and the gate's logits;
pyproject.toml holds the rest.

AVX-512, or AVX2 + FMA, where the CPU has them: each module picks its code at run time
(target attributes in _transfer.c, target_clones in _gate.c), so the build needs no -march
and runs on any x86-64."""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "specdenoise._transfer",
            ["src/specdenoise/_transfer.c"],
            depends=["src/specdenoise/_transfer_kernel.h", "src/specdenoise/_buffers.h"],
            extra_compile_args=["-O3", "-ffp-contract=fast"],
        ),
        Extension(
            "specdenoise._gate",
            ["src/specdenoise/_gate.c"],
            depends=["src/specdenoise/_buffers.h"],
            extra_compile_args=["-O3", "-ffp-contract=fast"],
        ),
    ]
)
