"""ament_python package thor_transition; also pip-installable (the Makefile installs it editable)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "thor_transition"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["config/*.yaml", "data/*"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob(PACKAGE + "/config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="THOR flight stack developers",
    maintainer_email="thor-dev@example.invalid",
    description="THOR forward transition: FT-b trajectory optimisation (CasADi), lookup tables and FT sequencer.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "thor-ft-tables = thor_transition.tables_cli:main",
            "thor-sequencer-node = thor_transition.sequencer_node:main",
            "sequencer_node = thor_transition.sequencer_node:main",
            "thor-transition-bench = thor_transition.bench:main",
        ],
    },
)
