"""The package list, found rather than written: every package under energyopt/ (a new one cannot be left out of
the wheel) and the two data packages that live at the repository's top (pyproject.toml maps their folders).
Everything else is in pyproject.toml."""

from setuptools import find_packages, setup

setup(packages=find_packages(include=["energyopt", "energyopt.*"]) + ["energyopt.robots", "energyopt.studies"])
