"""The stride kernel's build hook; every other piece of metadata is in pyproject.toml."""

from setuptools import setup

setup(cffi_modules=["rhex_gym/physics/_stride_build.py:ffibuilder"])
