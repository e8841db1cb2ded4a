"""ament_python build of clutch_rig: the physics core, the ROS 2 nodes and the CLI."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "clutch_rig"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["configs/*.yaml", "params/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
        (f"share/{PACKAGE}/params", glob("params/*.yaml")),
        (f"share/{PACKAGE}/layouts", glob("layouts/*.json")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="clutch_rig developers",
    maintainer_email="dev@clutch-rig.example.com",
    description="Virtual transmission test rig on ROS 2",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "clutch-rig = clutch_rig.cli:main",
            "sim = clutch_rig.nodes.sim:main",
            "shift_controller = clutch_rig.nodes.shift_controller:main",
            "record = clutch_rig.nodes.record:main",
            "replay = clutch_rig.nodes.replay:main",
            "live = clutch_rig.nodes.live:main",
        ],
    },
)
