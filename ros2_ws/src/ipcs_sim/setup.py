from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ipcs_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["config/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob(f"{PACKAGE}/config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
    ],
    install_requires=["setuptools"],
    extras_require={"test": ["pytest"]},
    zip_safe=False,
    maintainer="ipcs developers",
    maintainer_email="developers@ipcs-lab.org",
    description="Simulated rig: stand-in card and plant on the CAN bus, and the ROS-free simulate().",
    license="Apache-2.0",
    entry_points={"console_scripts": ["rig = ipcs_sim.rig_node:main"]},
)
