# Ch. 4.5.2, second study (Fig. 4.16): case 2 (inputs q2, q3: shaft rotation and tube
# extension, insertion q1 fixed), harder environment k_e = 500 N/m, the same trajectories and
# gains as case2-soft. The PRB joint stiffness follows the exposed length by the power law
# k = kappa q3^-sigma (Eq. 2.18). Thesis: "satisfactory tracking" (no number given).
name: case2-harder
description: case 2, harder wall (500 N/m), exponential force and cosine position
tube: ctr_inner                     # Table 2.4 inner tube (S = 27 mm, r = 27 mm)
prb:
  dof: 30                           # the thesis's 30-DoF PRB, variable length (Ch. 2.4.5)
  file: ctr_inner_30dof  # shipped; ctr prb fit ctr_inner --dof 30 --lengths 0.010:0.027:18
estimator: {method: proposed, eta: 0.5}
environment:
  wall_gap: 5.0e-6                  # the tip starts 5 um short of the tissue
  ke: 500.0                         # N/m, a harder tissue
controller:
  working_mode: case2               # q2, q3 move; the tube grows from the base
  architecture: hybrid              # Fig. 4.7 / 4.11
  rate: 1000.0                      # Hz
  ke_guess: null                    # k_e known, as in the thesis
  contact_threshold: 2.0e-5         # N
  approach_speed: 5.0e-5            # m/s: K_r ~ 350 N/m here, so the force rises ~17 uN a
                                    # tick at first touch (0.1 s approach)
gains:
  # Eq. (4.9) with both poles at -50 rad/s: kp = 2 w, ki = w^2 (critically damped, 20 ms)
  force: {kp: 100.0, ki: 2500.0}
  position: {kp: 100.0, ki: 2500.0}
  normal_kp: 10.0
reference:
  # Peel: the force rises from the contact threshold to 3 mN (well below the 7.5 mN limit)
  # with a 2.5 s time constant. On 500 N/m the tip goes 6 um into the tissue.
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
