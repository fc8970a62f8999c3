"""Run the plant node: ``python -m delay_lqr_ros.nodes.plant``."""

from .node import main

main()
