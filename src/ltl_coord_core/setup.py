from setuptools import find_packages, setup

package_name = "ltl_coord_core"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={"ltl_coord_core.ltl": ["grammar.lark"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/scenarios", ["scenarios/paper.yaml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="ltl-coord maintainers",
    maintainer_email="maintainers@users.noreply.ltlcoord.example",
    description="Pure core of ltl-coord (no ROS): LTL plan synthesis, control law, hybrid switching, "
    "simulation.",
    license="Apache-2.0",
)
