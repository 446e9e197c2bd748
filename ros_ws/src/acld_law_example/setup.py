from setuptools import find_packages, setup

package_name = "acld_law_example"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ACLD testbed maintainers",
    maintainer_email="maintainers@acld-testbed.org",
    description="Example plug-in control law for the ACLD controller node: positive position feedback.",
    license="Apache-2.0",
    entry_points={
        # The controller node finds the law by this name: ros2 param set /acld_controller controller ppf
        "acld_controller.laws": [
            "ppf = acld_law_example.ppf:PositivePositionFeedback",
        ],
    },
)
