from setuptools import find_packages, setup

package_name = "ltl_coord_agent"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={"ltl_coord_agent.ltl": ["grammar.lark"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="ltl-coord developers",
    maintainer_email="ltl-coord@example.org",
    description="LTL plan synthesis, decentralized control law, hybrid switching and the agent node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "agent_node = ltl_coord_agent.agent_node:main",
        ],
    },
)
