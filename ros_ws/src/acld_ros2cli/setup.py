from setuptools import find_packages, setup

package_name = "acld_ros2cli"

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
    description="The ros2 command where ros2cli and rosbag2 are not installed (the PyPI ROS 2 wheels).",
    license="Apache-2.0",
)
