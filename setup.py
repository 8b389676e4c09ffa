"""Build of the one compiled module, ``wbc._kernels``; everything else is in pyproject.toml."""

import numpy
from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "wbc._kernels",
            sources=["wbc/_kernels.c"],
            include_dirs=[numpy.get_include()],  # numpy's C API reads the arrays
            extra_compile_args=["-O3", "-std=c11", "-Wall", "-Wextra"],
        )
    ]
)
