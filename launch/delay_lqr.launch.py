"""Start the four delay_lqr_ros nodes with a params file; the launch ends with the episode.

``ros2 launch delay_lqr_ros delay_lqr.launch.py design_delay:=0.2 delay:=0.2``

Arguments (``ros2 launch delay_lqr_ros delay_lqr.launch.py --show-args``): ``params_file``
(default: the installed ``config/paper.yaml``), ``design_delay`` (controller), ``delay``
(delay node), ``mode`` (plant, delay node and recorder), ``record`` (plant), ``output_dir``
(recorder), ``namespace`` (all four); an empty value keeps the params file's.

The overrides go into a second params file with node sections ``/**/controller:`` and so
on: launch_ros writes ``parameters=[{...}]`` as a '/**' section, which does not override the
params file's own node sections.  Every node runs with ``exit_on_episode_end``: the plant
stops once its ``episode_end`` is acknowledged, the recorder once its files are written, and
the recorder's exit shuts the launch down (the controller and the delay node have stopped
on ``episode_end`` by then).  A node that fails (non-zero exit) shuts it down too.
"""

import contextlib
import os
import tempfile

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction
from launch.actions import RegisterEventHandler
from launch.event_handlers import OnProcessExit, OnShutdown
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
import yaml

PACKAGE = 'delay_lqr_ros'
NODES = ('plant', 'controller', 'delay', 'recorder')
ARGUMENTS = {
    # argument: (nodes it is given to, parameter type, description)
    'design_delay': (('controller',), float, 'Delay [s] the controller compensates'),
    'delay': (('delay',), float, 'Actual actuator delay [s] (the delay node)'),
    'mode': (('plant', 'delay', 'recorder'), str, "'lockstep' (sim time) or 'realtime'"),
    'record': (('plant',), str, 'Ground motion: a bundled record name or a .AT2 / .csv path'),
    'output_dir': (('recorder',), str, "Recorder output directory ('' = none)"),
}


def override_sections(values):
    """Return the params-file document of the given overrides: ``{'/**/node': ...}``.

    Parameters
    ----------
    values : dict
        Argument name -> text ('' = not given).

    Returns
    -------
    dict
    """
    sections = {node: {} for node in NODES}
    for name, text in values.items():
        if text == '':
            continue
        nodes, kind, _ = ARGUMENTS[name]
        value = kind(text)
        for node in nodes:
            sections[node][name] = value
    if values.get('mode') == 'realtime':
        for node in NODES:
            sections[node]['use_sim_time'] = False
    for node in NODES:
        sections[node]['exit_on_episode_end'] = True
    sections['plant']['wait_for_recorder'] = True
    return {f'/**/{node}': {'ros__parameters': params} for node, params in sections.items()}


def nodes(context):
    """Return the four Node actions and the handlers that end the launch."""
    values = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    with tempfile.NamedTemporaryFile('w', prefix='delay_lqr_overrides_', suffix='.yaml',
                                     delete=False) as file:
        yaml.safe_dump(override_sections(values), file)
    params_file = LaunchConfiguration('params_file').perform(context)
    namespace = LaunchConfiguration('namespace').perform(context)
    actions = {
        name: Node(package=PACKAGE, executable=name, name=name, namespace=namespace,
                   parameters=[params_file, file.name], output='screen')
        for name in NODES}

    def on_plant_exit(event, _context):
        if event.returncode != 0:
            return [LogInfo(msg=f'plant exited with status {event.returncode}'),
                    EmitEvent(event=Shutdown(reason='the plant failed'))]
        return None

    def on_recorder_exit(event, _context):
        return [EmitEvent(event=Shutdown(reason=f'recorder exited ({event.returncode})'))]

    return [*actions.values(),
            RegisterEventHandler(OnProcessExit(target_action=actions['plant'],
                                               on_exit=on_plant_exit)),
            RegisterEventHandler(OnProcessExit(target_action=actions['recorder'],
                                               on_exit=on_recorder_exit)),
            RegisterEventHandler(OnShutdown(on_shutdown=lambda *_: remove(file.name)))]


def remove(path):
    """Remove a file, if it is still there (each shutdown event calls this)."""
    with contextlib.suppress(FileNotFoundError):
        os.unlink(path)


def generate_launch_description():
    """Return the launch description (see the module docstring)."""
    paper = os.path.join(get_package_share_directory(PACKAGE), 'config', 'paper.yaml')
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=paper,
                              description='ROS 2 parameters file of the set-up'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='Namespace of the four nodes (e.g. rig1)'),
        *(DeclareLaunchArgument(name, default_value='', description=description
                                + " ('' = the params file's)")
          for name, (_, _, description) in ARGUMENTS.items()),
        OpaqueFunction(function=nodes),
    ])
