# The simulator node (ctr_simulator): the plant that stands in for the robot, set up as
# case1-soft-a (Ch. 4.5.1). SI units. `ctr launch` starts from these values and sets the
# scenario's own physics, the mode, the duration and the run directory's files on top.
/ctr/simulator:
  ros__parameters:
    tube_file: ctr_inner            # a tube YAML path or a shipped tube's name
    wall_x: 0.029070868002701852    # m, world X of the wall's free surface (20 um ahead of the tip)
    ke: 5.0                         # N/m, wall stiffness
    initial_joints: [0.01, -0.3, 0.02]               # q1 m, q2 rad, q3 m
    joint_limits: [0.0, 0.02, -1.0, 0.5, 0.01, 0.027]  # (low, high) of q1, q2, q3
    servo_time_constant: 0.001      # s, first-order lag of the joint servos
    rate: 1000.0                    # Hz, tick rate
    mode: realtime                  # realtime | lockstep
    wait: sleep                     # realtime: the metronome sleeps | spins between ticks
    duration: 0.0                   # s of simulated time, 0: until stopped
    lockstep_timeout: 10.0          # s of wall time a lockstep tick waits for its answer
    shape_rate: 30.0                # Hz of /ctr/tube_shape, 0: off
    shape_points: 32
