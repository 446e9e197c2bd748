from glob import glob

from setuptools import find_packages, setup

package_name = "acld_controller"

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
    description="Robust H-infinity and PD control of the ACLD beam: design core, CLI and node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "hinf = acld_controller.controller_node:main_hinf",
            "pd = acld_controller.controller_node:main_pd",
            "design = acld_controller.design_cli:main",
            "study = acld_controller.study_cli:main",
        ],
    },
)
