"""
Launch the fsmc_ros graph on a ROS 2 install: ``ros2 launch fsmc_ros fsmc_graph.launch.py``.

Arguments: ``mode`` (realtime | lockstep, default realtime), ``params_file`` (default the
package's ``config/paper.yaml``), ``use_plant`` (start the simulated plant; false on a real
base), ``use_dynamic`` (start the dynamic controller; for torque-controlled bases). In
lockstep every node but the plant uses sim time; the plant publishes ``/clock``.
The ``launch`` packages are imported inside the function, so this file also parses (and
``fsmc bringup`` works) where they are not installed.
"""


def generate_launch_description():  # noqa: D103 - the launch entry point
    import os

    from ament_index_python.packages import get_package_share_directory
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    share = get_package_share_directory('fsmc_ros')

    def nodes(context, *args, **kwargs):
        mode = LaunchConfiguration('mode').perform(context)
        params = LaunchConfiguration('params_file').perform(context)
        use_plant = LaunchConfiguration('use_plant').perform(context).lower() == 'true'
        use_dynamic = LaunchConfiguration('use_dynamic').perform(context).lower() == 'true'
        if mode not in ('realtime', 'lockstep'):
            raise RuntimeError(f'mode:={mode}: expected realtime or lockstep')
        sim_time = mode == 'lockstep'
        common = {'mode': mode}
        names = ['trajectory_generator', 'kinematic_controller']
        if use_dynamic:
            names.append('dynamic_controller')
        out = [Node(package='fsmc_ros', executable=name, name=name, output='screen',
                    emulate_tty=True,
                    parameters=[params, dict(common, use_sim_time=sim_time)])
               for name in names]
        if use_plant:
            out.append(Node(package='fsmc_ros', executable='simulated_plant',
                            name='simulated_plant', output='screen', emulate_tty=True,
                            parameters=[params, common]))
        return out

    return LaunchDescription([
        DeclareLaunchArgument('mode', default_value='realtime',
                              description='realtime or lockstep'),
        DeclareLaunchArgument('params_file',
                              default_value=os.path.join(share, 'config', 'paper.yaml'),
                              description='ROS 2 parameter file'),
        DeclareLaunchArgument('use_plant', default_value='true',
                              description='start the simulated plant (false on a real base)'),
        DeclareLaunchArgument('use_dynamic', default_value='true',
                              description='start the dynamic (torque) controller'),
        OpaqueFunction(function=nodes),
    ])
