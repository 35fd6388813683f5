# Ch. 4.5.1, third study (Fig. 4.14): case 1 (inputs q1, q2; exposed length fixed), hard
# environment k_e = 5e6 N/m, the same exponential force + cosine position as the first study.
# Thesis: "micron-scale tracking" (no number given).
name: case1-hard
description: case 1, hard wall (5e6 N/m), exponential force and cosine position
tube: ctr_inner                     # Table 2.4 inner tube (S = 27 mm, r = 27 mm)
prb:
  dof: 30                           # the thesis's 30-DoF PRB, variable length (Ch. 2.4.5)
  file: ctr_inner_30dof  # shipped; ctr prb fit ctr_inner --dof 30 --lengths 0.010:0.027:18
estimator: {method: proposed, eta: 0.5}
environment:
  wall_gap: 2.0e-6                  # the tip starts 2 um short of the wall
  ke: 5.0e6                         # N/m, hard (bone-like) surface
controller:
  working_mode: case1
  architecture: hybrid              # Fig. 4.7 / 4.11
  rate: 1000.0                      # Hz
  ke_guess: null                    # k_e known, as in the thesis
  contact_threshold: 2.0e-5         # N
  approach_speed: 1.0e-5            # m/s: on a hard wall K_r ~ 1/c_xx ~ 1100 N/m, so the
                                    # force rises 11 uN a tick at first touch (0.2 s approach)
gains:
  # Eq. (4.9) with both poles at -50 rad/s: kp = 2 w, ki = w^2 (critically damped, 20 ms)
  force: {kp: 100.0, ki: 2500.0}
  position: {kp: 100.0, ki: 2500.0}
  normal_kp: 10.0
reference:
  # Peel: the force rises from the contact threshold to 3 mN (well below the 7.5 mN limit)
  # with a 2.5 s time constant. On the hard wall the tip hardly moves along X (the tube
  # deflects by c_xx f ~ 3 um); the robot compliance is all of K_r^-1.
  force: {type: exponential, start: 2.0e-5, final: 3.0e-3, time_constant: 2.5}
  # Meanwhile the tip sweeps 200 um along the surface and back every 4 s: peak tangential
  # speed 2 pi 100 um / 4 s = 157 um/s; the combined tip speed stays in the 100-500 um/s band.
  position: {type: cosine, start: 0.0, amplitude: 1.0e-4, period: 4.0}
safety: {force_ceiling: 7.5e-3, tip_speed: 5.0e-4}
joints:
  initial: [0.010, -0.3, 0.020]     # shaft 10 mm in, 0.3 rad below the wall normal, 20 mm out
  limits: [[0.0, 0.020], [-1.0, 0.5], [0.010, 0.027]]
  servo_time_constant: 0.001        # s, high-gain position servos
tracker: {noise: 0.0, angle_noise: 0.0, latency: 0.0, seed: 0}   # noise-free, as the thesis
evaluation: {settle_time: 0.1}      # s: errors count 0.1 s (5 loop time constants) after touch-down
duration: 8.0                       # s
