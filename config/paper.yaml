# The paper's set-up ("Optimal control method with time delay in control", sect. 6):
# three identical stories, one actuator in story 1, T = 0.002 s, the Caltech El Centro 1940 NS
# record at 0.12 g, 8 s.  (The recorder's output_dir is not set here: give it with -p.)
# A ROS 2 parameters file: ros2 run delay_lqr_ros <node> --ros-args --params-file paper.yaml
# '/**/plant' is the node named plant in any namespace (e.g. -r __ns:=/rig1 too).
/**:
  ros__parameters:
    use_sim_time: true              # lockstep: every node runs on the plant's /clock
    sample_period: 0.002            # s
    masses: [1000.0, 1000.0, 1000.0]          # kg, floor 1 first
    stiffnesses: [980000.0, 980000.0, 980000.0]  # N/m, story 1 first
    dampings: [1407.0, 1407.0, 1407.0]        # N s/m
    actuator_stories: [1]           # 1-based story of each actuator
/**/plant:
  ros__parameters:
    record: elcentro_1940_ns_caltech  # bundled name, or a .AT2 / .csv file path
    pga_g: 0.12                     # peak ground acceleration over the episode, in g
    duration: 8.0                   # s
    force_limit: 0.0                # N, 0 = no limit
/**/controller:
  ros__parameters:
    q: [1.0e+5, 1.0e+4, 1.0e+3, 1.0, 1.0, 1.0]  # diagonal of Q (or the full matrix, row-major)
    r: [1.806e-10]                  # diagonal of R (or the full matrix)
    design_delay: 0.0               # s
/**/delay:
  ros__parameters:
    delay: 0.0                      # s, actual actuator delay
