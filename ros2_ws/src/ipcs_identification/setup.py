from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ipcs_identification"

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
    description=("Offline identification of the rig from measured data: the model check and the friction "
                 "identification of Section 3 (ROS-free)."),
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "model_check = ipcs_identification.model_check.cli:main",
        "identify_fit = ipcs_identification.rig_friction.cli:main",
    ]},
)
