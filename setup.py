"""ament_python package hydraulics_hil (see package.xml)."""
import runpy
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "hydraulics_hil"

# Executables: `ros2 run hydraulics_hil <name>` on a ROS 2 install (colcon puts
# them into lib/hydraulics_hil/), console scripts of the venv on a pip install.
NODES = runpy.run_path("hydraulics_app/executables.py")["EXECUTABLES"]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["hydraulics_hil*", "hydraulics_sim*", "hydraulics_ctrl*",
                                    "hydraulics_can*", "hydraulics_app*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.*"))),
        # each plant's own config folder (config/<plant>/: signal table, DBC)
        *[(f"share/{PACKAGE}/{folder}", sorted(glob(f"{folder}/*.*")))
          for folder in sorted(glob("config/*/"))],
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hydraulics_hil developers",
    maintainer_email="hydraulics-hil@example.com",
    description="Hardware-in-the-loop stack for hydraulic pumps and actuators",
    license="Apache-2.0",
    python_requires=">=3.10",
    # each through hydraulics_app.run, which handles SIGTERM before the node's module is imported
    entry_points={"console_scripts": [f"{name} = hydraulics_app.run:{name}" for name in NODES]},
)
