from glob import glob

from setuptools import find_packages, setup

package_name = "acld_identification"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["data/*"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ACLD testbed maintainers",
    maintainer_email="maintainers@acld-testbed.org",
    description="MCAP session recording, bag replay and OKID/ERA identification of the ACLD beam.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "record = acld_identification.recorder_node:main",
            "play = acld_identification.play_cli:play_entry",
            "identifier = acld_identification.identifier_node:main",
            "era = acld_identification.era_cli:main",
        ],
    },
)
