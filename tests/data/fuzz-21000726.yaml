name: fuzz-21000726
description: ctr fuzz case
duration: 0.19973935442140328
prb:
  dof: 30
  file: ctr_inner_30dof
estimator:
  method: prb_statics
  eta: 0.15917953626245718
  point_contact: true
  bandwidth: null
  wall_drift: 0.0
  mismatch_window: 0.16399398436065116
environment:
  wall_gap: 7.77824389326066e-06
  ke: 1954.7257668580194
  friction: 0.20603318799469034
  normal_angle: 0.0
  motion:
    amplitude: 0.0
    frequency: 0.0
controller:
  working_mode: redundant
  architecture: hybrid
  rate: 506.4279881894973
  contact_threshold: 0.00046633577830323194
  approach_speed: 0.00042722489742369187
  ke_guess: null
  joint_weights:
  - 6.580283496018813
  - 8.518018818984801
  - 7.843863675534639
  touchdown_confidence: 2.9738225791635737
  ceiling_confidence: 6.046088843369468
  force_sigma_limit: 0.002835490365823809
gains:
  force:
    kp: 71.63204955052478
    ki: 2337.4568946335817
  position:
    kp: 253.328471830029
    ki: 18518.465959735546
  normal_kp: 23.942360621605296
reference:
  force:
    type: constant
    value: 0.004188375820693956
  position:
    type: exponential
    start: -7.011432023027668e-07
    final: 1.6276670482103938e-05
    time_constant: 0.430700513329862
safety:
  force_ceiling: 0.0042588095070610985
  tip_speed: 0.0004464785946522883
  above_retinal_limit: false
joints:
  initial:
  - 0.005956229959282819
  - 0.011205072595208199
  - 0.015577029662414078
  limits:
  - - 0.002146751300320131
    - 0.02065225152817388
  - - -0.34689542543393764
    - 0.22215878683175572
  - - 0.014799021163946624
    - 0.017201625953898757
  servo_time_constant: 0.002606228762501327
tracker:
  latency: 0.003949228807732546
  seed: 1041675437
  noise: 0.0
  angle_noise: 0.0
evaluation:
  settle_time: 0.09523334323109404
tube: ctr_inner
