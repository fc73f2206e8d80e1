from setuptools import find_packages, setup

package_name = "ltl_coord_viz"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="ltl-coord maintainers",
    maintainer_email="maintainers@users.noreply.ltlcoord.example",
    description="The ltl-coord live view: the team's observer topics served to Foxglove.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "foxglove_bridge = ltl_coord_viz.foxglove_bridge:main",
        ],
    },
)
