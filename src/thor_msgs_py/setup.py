"""ament_python package thor_msgs_py; also pip-installable (the Makefile installs it editable)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "thor_msgs_py"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["config/*.yaml", "config/*.xml", "data/*"],
                  PACKAGE + ".importers.maps": ["*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob(PACKAGE + "/config/*.yaml") + glob(PACKAGE + "/config/*.xml")),
    ],
    install_requires=["setuptools"],  # the rest (numpy, scipy, mcap, pyulog, ...) is in requirements.txt
    zip_safe=False,
    maintainer="THOR flight stack developers",
    maintainer_email="thor-dev@example.invalid",
    description="THOR message boundary: topic names, QoS, frames, actuator names, converters, MCAP recording I/O.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "thor-record = thor_msgs_py.record:main",
            "thor-play = thor_msgs_py.play:main",
            "thor-launch = thor_msgs_py.launch:main",
            "thor-bag-recover = thor_msgs_py.record:recover_main",
            "thor-import = thor_msgs_py.importers.cli:main",
            "recorder = thor_msgs_py.record:main",
            "player = thor_msgs_py.play:main",
        ],
    },
)
