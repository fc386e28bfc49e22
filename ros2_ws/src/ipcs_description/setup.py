from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ipcs_description"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/urdf", glob("urdf/*.urdf")),
        (f"share/{PACKAGE}/rviz", glob("rviz/*.rviz")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="ipcs developers",
    maintainer_email="developers@ipcs-lab.org",
    description="The rig's URDF, an RViz config and a MarkerArray publisher of the live joint states.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["robot_markers = ipcs_description.robot_markers:main"]},
)
