name: fuzz-365
description: ctr fuzz case
duration: 0.2404207445562908
prb:
  dof: 11
estimator:
  method: model
  eta: 0.3990738158516567
  point_contact: false
  bandwidth: null
  wall_drift: 0.0
  mismatch_window: 0.30819827524948645
environment:
  wall_gap: 1.0233798749113196e-06
  ke: 258949.0657838778
  friction: 0.3608320704618175
  normal_angle: 0.09083413688319059
  motion:
    amplitude: 0.0
    frequency: 0.0
controller:
  working_mode: case1
  architecture: hybrid
  rate: 709.570677339928
  contact_threshold: 0.000402318640469236
  approach_speed: 4.706414410955167e-05
  ke_guess: 39077.755155825515
  touchdown_confidence: 2.147664382542673
  ceiling_confidence: 5.280714051295288
  force_sigma_limit: 0.0019701823991312524
gains:
  force:
    kp: 260.4751707302488
    ki: 30347.528798029038
    kd: 0.0045022527094284535
  position:
    kp: 100.25699830444077
    ki: 3535.3680103851357
  normal_kp: 5.917840240592621
reference:
  force:
    type: exponential
    start: 0.00020550391280052638
    final: 0.0018416059872351778
    time_constant: 0.514040061542235
  position:
    type: ramp
    start: -4.5439335029724325e-07
    final: -0.00010561868431341797
    duration: 0.26325259419772007
safety:
  force_ceiling: 0.0030701848225875342
  tip_speed: 0.00011595943574016485
  above_retinal_limit: false
joints:
  initial:
  - 0.008865175377060077
  - -0.10367689415493753
  - 0.014746359570192245
  limits:
  - - 0.006009958432339946
    - 0.01722971438439017
  - - -0.4867036267922473
    - 0.21283156170126083
  - - 0.014433163282111845
    - 0.03179128602375864
  servo_time_constant: 0.0023597251917583445
tracker:
  latency: 0.00422790864364145
  seed: 389355437
  noise: 2.2895143794157786e-08
  angle_noise: 6.70632497929213e-05
evaluation:
  settle_time: 0.01412866518907361
tube:
  name: fuzz tube
  length: 0.04099042379593953
  youngs_modulus: 55501748495.60612
  outer_diameter: 0.00046446014355381324
  inner_diameter: 0.0001259387604035878
  radius_of_curvature: 0.029956043853225
