from glob import glob

from setuptools import find_packages, setup

package_name = "acld_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["data/*"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/launch/presets", glob("launch/presets/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ACLD testbed maintainers",
    maintainer_email="maintainers@acld-testbed.org",
    description="Graph bringup, experiment, report and the fallback ros2 command of the ACLD testbed.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "graph = acld_bringup.graph:main",
            "compose = acld_bringup.compose:main",
            "experiment = acld_bringup.experiment_cli:main",
            "report = acld_bringup.report:main",
            "foxglove = acld_bringup.foxglove_bridge:main",
        ],
    },
)
