"""Packaging that pyproject.toml cannot say: ship recipes/ and manifests/ inside the package.

The repository keeps them at the top level (the project layout names them there); a wheel
installs them as ``jacquard_cl_gen/_shipped/recipes`` and ``.../manifests``, where
``jacquard_cl_gen/resources.py`` reads them. Nothing is copied in the repository.
"""

from setuptools import find_packages, setup

SHIPPED = {
    "jacquard_cl_gen._shipped.recipes": "recipes",
    "jacquard_cl_gen._shipped.manifests": "manifests",
}

setup(
    packages=find_packages(include=["jacquard_cl_gen", "jacquard_cl_gen.*"]) + list(SHIPPED),
    package_dir=SHIPPED,
    package_data={
        "jacquard_cl_gen": ["py.typed"],  # PEP 561: the package's annotations are for type checkers
        "jacquard_cl_gen._shipped.recipes": ["*.yaml"],
        "jacquard_cl_gen._shipped.manifests": ["*.json"],
    },
)
