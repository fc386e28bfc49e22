from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ipcs_tools"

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
    description="Stand-ins for ros2cli where none is installed: topic echo and hz, a rosbag2 recorder, the ros2 shim.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["echo = ipcs_tools.echo:main", "record = ipcs_tools.recorder:main",
                                     "cli = ipcs_tools.cli:main"]},
)
