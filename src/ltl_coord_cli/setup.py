from glob import glob

from setuptools import find_packages, setup

package_name = "ltl_coord_cli"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={"ltl_coord_cli.bench": ["fastdds/*.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/ltl-patterns", glob("ltl-patterns/*")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="ltl-coord maintainers",
    maintainer_email="maintainers@users.noreply.ltlcoord.example",
    description="The ltl-coord command line: run, plan, check, inspect, record, benchmark.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "ltl-coord = ltl_coord_cli.main:entry",
        ],
    },
)
