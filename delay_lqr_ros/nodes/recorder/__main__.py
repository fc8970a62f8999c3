"""Run the recorder node: ``python -m delay_lqr_ros.nodes.recorder``."""

from .node import main

main()
