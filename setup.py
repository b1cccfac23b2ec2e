"""ament_python package that also installs with pip (ROS 2 from the ros-* wheels)."""

from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "planner_scp"
HERE = Path(__file__).parent


def share_files(folder):
    """folder/** -> share/planner_scp/folder/** (config: found at run time by planner_scp.files.resources)."""
    out = {}
    for path in sorted((HERE / folder).rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts:
            dest = str(Path("share", PACKAGE, path.parent.relative_to(HERE)))
            out.setdefault(dest, []).append(str(path.relative_to(HERE)))
    return list(out.items())


setup(
    name=PACKAGE,
    version="0.1.0",
    description="Learning-accelerated GuSTO trajectory planner for Astrobee, with ROS 2 nodes",
    license="Apache-2.0",
    python_requires=">=3.10",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["models/*.pt", "models/*.json", "models/*.npz"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE, ["LICENSE"]),
        *share_files("config"),
        *share_files("launch"),
    ],
    install_requires=[
        "numpy",
        "scipy",
        "osqp>=1.0",
        "qdldl",
        "mcap",
        "rosbags",
        "pyyaml",
        "threadpoolctl",
    ],
    extras_require={
        # the learned initial guesses (nn, nn_set, auto's network candidate) and the training pipeline; without
        # it the planner plans cold, geometric and auto (torch 2.13.0 CPU: an unpinned torch pulls a CUDA build)
        "learning": ["torch==2.13.0"],
        "ros": [
            "ros-rclpy", "ros-rmw-fastrtps-cpp", "ros-std-msgs", "ros-geometry-msgs",
            "ros-nav-msgs", "ros-trajectory-msgs", "ros-visualization-msgs", "ros-diagnostic-msgs",
        ],
        "peer": ["casadi>=3.6"],
        "ipm": ["clarabel>=0.11"],
        "dataset": ["tqdm", "joblib", "dask[distributed]"],
        "analysis": ["matplotlib"],
        "test": ["pytest", "hypothesis", "ruff"],
    },
    zip_safe=True,
    entry_points={
        "console_scripts": [
            "planner-scp = planner_scp.cli:main",
            # one executable per node (ros2 run planner_scp <name>; installed under lib/planner_scp)
            "planner_scp = planner_scp.ros.node:main",
            "choreographer = choreographer_sim.ros.nodes:choreographer_main",
            "simulator = choreographer_sim.ros.nodes:simulator_main",
            "planner_trapezoidal = choreographer_sim.ros.nodes:trapezoidal_main",
            "recorder = choreographer_sim.ros.nodes:recorder_main",
            "mission = choreographer_sim.ros.mission:main",
            # the whole stand-in stack in one process
            "choreographer_sim = choreographer_sim.ros.main:main",
        ],
        # the learned initial guesses register themselves into planner_scp.guesses (the core never imports them)
        "planner_scp.guesses": ["learning = planner_scp.learning.guesses:register"],
        # choreographer_sim's subcommands of planner-scp (analyze, mission)
        "planner_scp.cli": ["choreographer_sim = choreographer_sim.cli:register"],
    },
)
