"""The plant node: the building integrated under the applied force, one stepper per mode.

:mod:`.node` is the node (``ros2 run delay_lqr_ros plant``: topics, parameters, start-up and
peer matching), :mod:`.stepper` what both modes share, :mod:`.lockstep` and :mod:`.realtime`
the two ways of stepping, and :mod:`.params` the plant's parameters.
"""
