# Ch. 4.5.1, second study (Fig. 4.13): case 1 (inputs q1, q2; exposed length fixed), soft
# environment k_e = 5 N/m, cosine force + exponential position. Thesis: max tracking error
# 12 uN (force) and 0.2 um (position).
name: case1-soft-b
description: case 1, soft wall (5 N/m), cosine force and exponential position
tube: ctr_inner                     # Table 2.4 inner tube (S = 27 mm, r = 27 mm)
prb:
  dof: 30                           # the thesis's 30-DoF PRB, variable length (Ch. 2.4.5)
  file: ctr_inner_30dof  # shipped; ctr prb fit ctr_inner --dof 30 --lengths 0.010:0.027:18
estimator: {method: proposed, eta: 0.5}
environment:
  wall_gap: 2.0e-5                  # the tip starts 20 um short of the tissue
  ke: 5.0                           # N/m, soft retina
controller:
  working_mode: case1
  architecture: hybrid              # Fig. 4.7 / 4.11
  rate: 1000.0                      # Hz
  ke_guess: null                    # k_e known, as in the thesis
  contact_threshold: 2.0e-5         # N
  approach_speed: 2.0e-4            # m/s: touches the tissue after 0.1 s
gains:
  # Eq. (4.9) with both poles at -50 rad/s: kp = 2 w, ki = w^2 (critically damped, 20 ms)
  force: {kp: 100.0, ki: 2500.0}
  position: {kp: 100.0, ki: 2500.0}
  normal_kp: 10.0
reference:
  # Cyclic loading: the force swings from the contact threshold up to 2 mN and back every 5 s
  # (peak rate 2 pi 1 mN / 5 s = 1.26 mN/s, i.e. the tip moves into the 5 N/m tissue at up to
  # 250 um/s), never above 7.5 mN and never letting go of the tissue.
  force: {type: cosine, start: 2.0e-5, amplitude: 1.0e-3, period: 5.0}
  # Meanwhile the tip peels 200 um along the surface, starting at 200 um/s and slowing with a
  # 1 s time constant; combined tip speed at most ~260 um/s.
  position: {type: exponential, start: 0.0, final: 2.0e-4, time_constant: 1.0}
safety: {force_ceiling: 7.5e-3, tip_speed: 5.0e-4}
joints:
  initial: [0.010, -0.3, 0.020]     # shaft 10 mm in, 0.3 rad below the wall normal, 20 mm out
  limits: [[0.0, 0.020], [-1.0, 0.5], [0.010, 0.027]]
  servo_time_constant: 0.001        # s, high-gain position servos
tracker: {noise: 0.0, angle_noise: 0.0, latency: 0.0, seed: 0}   # noise-free, as the thesis
evaluation: {settle_time: 0.1}      # s: errors count 0.1 s (5 loop time constants) after touch-down
duration: 10.0                      # s, two force cycles
