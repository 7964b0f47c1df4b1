"""ament_python package thor_dynamics; also pip-installable (the Makefile installs it editable)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "thor_dynamics"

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
    description="THOR monocopter and transition dynamics, sensors and simulator core (pure Python, no rclpy in the core).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "thor-sim = thor_dynamics.cli:sim_main",
            "thor-plot = thor_dynamics.cli:plot_main",
            "thor-report = thor_dynamics.report:main",
            "thor-bench = thor_dynamics.bench:main",
            "thor-sweep = thor_dynamics.sweep:main",
            "thor-diagnose = thor_dynamics.diagnosis.cli:main",
            "thor-blind-benchmark = thor_dynamics.diagnosis.blind_benchmark:main",
            "thor-sim-node = thor_dynamics.sim_node:main",
            "sim_node = thor_dynamics.sim_node:main",
        ],
    },
)
