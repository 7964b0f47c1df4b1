"""ament_python package thor_control; also pip-installable (the Makefile installs it editable)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "thor_control"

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
    description="THOR flight control laws: yaw-rate PI lock, collective, cyclic (electronic swashplate), FT-a cascade, cruise.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "thor-controller-node = thor_control.controller_node:main",
            "controller_node = thor_control.controller_node:main",
            "thor-control-bench = thor_control.bench:main",
        ],
        # the scenario registry of thor_dynamics.scenarios.all_scenarios (no import upwards)
        "thor.scenarios": [
            "thor_control = thor_control.scenarios:CONTROL_SCENARIOS",
        ],
    },
)
