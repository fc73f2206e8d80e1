from setuptools import find_packages, setup

package_name = "ltl_coord_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={"ltl_coord_ros": ["fastdds/*.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="ltl-coord maintainers",
    maintainer_email="maintainers@users.noreply.ltlcoord.example",
    description="ROS 2 helpers of ltl-coord: QoS profiles and topic names, the CDR wire codec, stamps, "
    "conversions, spinning.",
    license="Apache-2.0",
)
